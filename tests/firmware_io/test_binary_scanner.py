"""The shared binary frame scanner against the three sync-scan loops it replaced.

`_Old*` below are frozen copies of the feed loops the JY901, NLink and tag/base parsers had before they
moved onto `binary.FrameScanner`; they are the reference, kept here only. The same seeded streams
(valid frames, frames with a broken checksum or content, false headers announcing long frames, foreign
and random bytes, then random damage) are split at random points and fed to a reference parser and to
the current one: every call must return the same items (same kinds, details, counts and order, records
equal field by field), and afterwards the stats and the held bytes must be equal.
"""
from __future__ import annotations

import dataclasses
import functools
import random
import struct
import zlib
from types import MappingProxyType

import pytest

from firmware_io.errors import BAD_CHECKSUM, BAD_FRAME, BAD_PROM, NO_PROM, SKIPPED, ParseErrorEvent
from firmware_io.parsers import anchors, jy901, ms5611, nlink, tag_frame
from firmware_io.parsers.base import Reject
from firmware_io.parsers.binary import BYTE_SUM, NOT_A_FRAME, Checksum, FrameScanner, Framing
from firmware_io.parsers.jy901 import Jy901Frame, Jy901Parser
from firmware_io.parsers.ms5611_lines import Ms5611Prom
from firmware_io.parsers.nlink import NlinkParser
from firmware_io.parsers.tag_frame import BaseEncoder, BaseFrameParser, TagEncoder, TagFrameParser
from firmware_io.records import BaroSample, ImuSample, RangeFrame

N_CASES = 10_000
BYTEWISE_FRACTION = 0.03
POOL_SIZE = 300  # sets of pieces per protocol the cases draw from
CASES_PER_PARSER = 50  # a parser pair lives this many cases, so state carried across streams is compared too


# ------------------------------------------------------------------------------ the reference (frozen)


_OLD_KNOWN_TYPES = frozenset(range(0x50, 0x5B))


def _old_skipped(protocol, t_ns, n):
    return ParseErrorEvent(t_ns=t_ns, protocol=protocol, kind=SKIPPED, n_bytes=n, detail="no frame header")


class _OldJy901(Jy901Parser):
    def feed(self, data, t_ns):
        buf = self._buf
        buf += data
        out = []
        n = len(buf)
        i = 0
        skip = 0
        stats = self.stats
        while True:
            j = buf.find(0x55, i)
            if j < 0:
                skip += n - i
                i = n
                break
            skip += j - i
            i = j
            if n - i < 11:
                break
            typ = buf[i + 1]
            if typ not in _OLD_KNOWN_TYPES:
                skip += 1
                i += 1
                continue
            if sum(buf[i:i + 10]) & 0xFF != buf[i + 10]:
                ev = ParseErrorEvent(t_ns, "jy901", BAD_CHECKSUM, 0, f"type 0x{typ:02x}")
                stats.bad_checksum += 1
                out.append(ev)
                skip += 1
                i += 1
                continue
            if skip:
                stats.skipped_bytes += skip
                out.append(_old_skipped("jy901", t_ns, skip))
                skip = 0
            out.append(Jy901Frame(t_ns, typ, bytes(buf[i + 2:i + 10])))
            stats.frames += 1
            i += 11
        del buf[:i]
        if skip:
            stats.skipped_bytes += skip
            out.append(_old_skipped("jy901", t_ns, skip))
        return out


def _old_i24(b, i):
    v = b[i] | b[i + 1] << 8 | b[i + 2] << 16
    return v - (1 << 24) if v & 0x800000 else v


def _old_candidate_length(buf, k):
    mark = buf[k + 1]
    if mark == 0x01:
        return 128
    if mark == 0x04 and len(buf) - k >= 4:
        length = buf[k + 2] | buf[k + 3] << 8
        if 120 <= length <= 119 + 13 * 255 + 1 and (length - 120) % 13 == 0:
            return length
    return 0


class _OldNlink(NlinkParser):
    def feed(self, data, t_ns):
        buf = self._buf
        buf += data
        out = []
        n = len(buf)
        i = 0
        skip = 0
        stats = self.stats
        while True:
            j = buf.find(0x55, i)
            if j < 0:
                skip += n - i
                i = n
                break
            skip += j - i
            i = j
            if n - i < 2:
                break
            mark = buf[i + 1]
            if mark == 0x01:
                length = 128
            elif mark == 0x04:
                if n - i < 4:
                    break
                length = buf[i + 2] | buf[i + 3] << 8
                if length < 120 or length > 119 + 13 * 255 + 1 or (length - 120) % 13:
                    skip += 1
                    i += 1
                    continue
            else:
                skip += 1
                i += 1
                continue
            if n - i < length:
                k = self._old_next_complete(i + 1)
                if k < 0:
                    break
                skip += k - i
                i = k
                continue
            frame = buf[i:i + length]
            if sum(memoryview(frame)[:-1]) & 0xFF != frame[-1]:
                stats.bad_checksum += 1
                out.append(ParseErrorEvent(t_ns, "nlink", BAD_CHECKSUM, 0, f"mark 0x{mark:02x} length {length}"))
                skip += 1
                i += 1
                continue
            rec = self._old_decode(frame, mark, t_ns)
            if rec is None:
                stats.bad_frame += 1
                out.append(ParseErrorEvent(t_ns, "nlink", BAD_FRAME, 0, "node count does not match length"))
                skip += 1
                i += 1
                continue
            if skip:
                stats.skipped_bytes += skip
                out.append(_old_skipped("nlink", t_ns, skip))
                skip = 0
            out.append(rec)
            stats.frames += 1
            i += length
        del buf[:i]
        if skip:
            stats.skipped_bytes += skip
            out.append(_old_skipped("nlink", t_ns, skip))
        return out

    def _old_next_complete(self, start):
        buf = self._buf
        n = len(buf)
        k = buf.find(0x55, start)
        while 0 <= k and n - k >= 2:
            length = _old_candidate_length(buf, k)
            if length and n - k >= length and sum(memoryview(buf)[k:k + length - 1]) & 0xFF == buf[k + length - 1]:
                return k
            k = buf.find(0x55, k + 1)
        return -1

    def _old_decode(self, f, mark, t_ns):
        amap = self.anchor_map
        ranges = {}
        rssi = {}
        if mark == 0x01:
            for k in range(8):
                mm = _old_i24(f, 22 + 3 * k)
                if mm != 0:
                    ranges[anchors.name(str(k), amap)] = mm / 1000.0
            return RangeFrame(t_ns=t_ns, ranges_m=ranges, source=self.source)
        count = f[118]
        if 119 + 13 * count + 1 != len(f):
            return None
        for k in range(count):
            o = 119 + 13 * k
            name = anchors.name(str(f[o + 1]), amap)
            ranges[name] = _old_i24(f, o + 2) / 1000.0
            if f[o + 6]:
                rssi[name] = f[o + 6] / -2.0
        return RangeFrame(t_ns=t_ns, ranges_m=ranges, rssi_dbm=rssi, source=self.source)


class _OldTagMixin:
    """The old tag/base feed loop and block decoder (whose private `_Reject` is `Reject` here), with the
    old JY901 loop for the IMU block."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._jy = _OldJy901()

    def feed(self, data, t_ns):
        buf = self._buf
        buf += data
        out = []
        n = len(buf)
        i = 0
        skip = 0
        stats = self.stats
        kind = self.kind
        while True:
            j = buf.find(0xA5, i)
            if j < 0:
                skip += n - i
                i = n
                break
            skip += j - i
            i = j
            if n - i < 3:
                break
            if buf[i + 1] != kind:
                skip += 1
                i += 1
                continue
            total = 9 + buf[i + 2] + 2
            if n - i < total:
                k = self._old_next_complete(i + 1)
                if k < 0:
                    break
                skip += k - i
                i = k
                continue
            frame = memoryview(buf)[i:i + total]
            crc = frame[total - 2] | frame[total - 1] << 8
            if tag_frame.crc16(frame[2:total - 2]) != crc:
                frame.release()
                stats.bad_checksum += 1
                out.append(ParseErrorEvent(t_ns, self.protocol, BAD_CHECKSUM, 0, "CRC-16 mismatch"))
                skip += 1
                i += 1
                continue
            _, _, plen, seq, t_us = tag_frame._HEAD.unpack_from(frame)
            payload = bytes(frame[9:9 + plen])
            frame.release()
            try:
                recs = self._payload(payload, seq, t_ns)
            except Reject as r:
                stats.bad_frame += 1
                out.append(ParseErrorEvent(t_ns, self.protocol, BAD_FRAME, 0, str(r)))
                skip += 1
                i += 1
                continue
            if skip:
                stats.skipped_bytes += skip
                out.append(_old_skipped(self.protocol, t_ns, skip))
                skip = 0
            if self.emit_headers:
                out.append(tag_frame.TagFrameHeader(t_ns, self.location, seq, t_us, plen))
            out.extend(recs)
            stats.frames += 1
            i += total
        del buf[:i]
        if skip:
            stats.skipped_bytes += skip
            out.append(_old_skipped(self.protocol, t_ns, skip))
        return out

    def _payload(self, p, seq, t_ns):
        out = []
        raw = None
        prom = None
        uwb = None
        jy = None
        k = 0
        allowed = (0x02, 0x03) if self.kind == 0x5B else (0x01, 0x02, 0x03, 0x04)
        while k < len(p):
            bt = p[k]
            k += 1
            if bt not in allowed:
                raise Reject(BAD_FRAME, f"block type 0x{bt:02x} not allowed here")
            if bt == 0x02:
                if k + 6 > len(p):
                    raise Reject(BAD_FRAME, "short MS5611 raw block")
                raw = (int.from_bytes(p[k:k + 3], "little"), int.from_bytes(p[k + 3:k + 6], "little"))
                k += 6
            elif bt == 0x03:
                if k + 16 > len(p):
                    raise Reject(BAD_FRAME, "short PROM block")
                prom = struct.unpack_from("<8H", p, k)
                k += 16
            else:
                if k >= len(p):
                    raise Reject(BAD_FRAME, "block without count")
                cnt = p[k]
                size = 1 + cnt * (6 if bt == 0x01 else 11)
                if k + size > len(p):
                    raise Reject(BAD_FRAME, "block longer than frame")
                body = p[k + 1:k + size]
                k += size
                if bt == 0x01:
                    uwb = body
                else:
                    jy = body
        if prom is not None:
            if ms5611.prom_crc_ok(prom):
                self.prom = prom
                out.append(Ms5611Prom(t_ns, prom))
            else:
                out.append(ParseErrorEvent(t_ns, self.protocol, BAD_PROM, 0, "PROM CRC4 mismatch"))
        uwb_src, baro_src, _ = self._sources
        if uwb is not None:
            ranges = {}
            rssi = {}
            for o in range(0, len(uwb), 6):
                name = anchors.name(str(uwb[o]), self.anchor_map)
                ranges[name] = int.from_bytes(uwb[o + 1:o + 5], "little", signed=True) / 1000.0
                if uwb[o + 5]:
                    rssi[name] = uwb[o + 5] / -2.0
            out.append(RangeFrame(t_ns=t_ns, ranges_m=ranges, rssi_dbm=rssi, seq=seq, source=uwb_src))
        if raw is not None:
            if self.prom is None:
                out.append(ParseErrorEvent(t_ns, self.protocol, NO_PROM, 0, "MS5611 raw words before any valid PROM"))
            else:
                r = ms5611.compensate(self.prom, *raw)
                out.append(BaroSample(t_ns=t_ns, location=self.location, pressure_pa=r.pressure_pa,
                                      temp_c=r.temp_c, seq=seq, source=baro_src))
        if jy is not None:
            for item in self._jy.feed(jy, t_ns):
                if isinstance(item, jy901.Jy901Frame):
                    out.extend(self._asm.push(item, seq))
                else:
                    out.append(item)
            self._jy._buf.clear()
            out.extend(self._asm.flush())
        return out

    def _old_next_complete(self, start):
        buf = self._buf
        n = len(buf)
        k = buf.find(0xA5, start)
        while 0 <= k and n - k >= 3:
            total = 9 + buf[k + 2] + 2
            if buf[k + 1] == self.kind and n - k >= total and \
                    tag_frame.crc16(memoryview(buf)[k + 2:k + total - 2]) == (buf[k + total - 2] | buf[k + total - 1] << 8):
                return k
            k = buf.find(0xA5, k + 1)
        return -1


class _OldTag(_OldTagMixin, TagFrameParser):
    pass


class _OldBase(_OldTagMixin, BaseFrameParser):
    pass


# ------------------------------------------------------------------------------ stream material


def _imu(rng):
    return ImuSample(t_ns=0, acc_mps2=(rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-20, 20)),
                     gyro_radps=(rng.uniform(-3, 3), 0.1, -0.2) if rng.random() < 0.8 else None,
                     quat_wxyz=(1.0, 0.0, 0.0, 0.0) if rng.random() < 0.8 else None)


def _ranges(rng, ids, seq=None):
    chosen = rng.sample(ids, rng.randrange(0, len(ids) + 1))
    return RangeFrame(t_ns=0, ranges_m={a: rng.uniform(-1.0, 40.0) for a in chosen},
                      rssi_dbm={a: -rng.uniform(0.0, 120.0) for a in chosen if rng.random() < 0.5}, seq=seq)


def _baro(rng, location="tag"):
    return BaroSample(t_ns=0, location=location, pressure_pa=rng.uniform(90_000.0, 105_000.0), temp_c=rng.uniform(-30, 60))


def _with_sum8(body: bytes | bytearray) -> bytes:
    return bytes(body) + bytes((sum(body) % 256,))


def _jy901_pieces(rng):
    """Good frames of every known type, a wrong checksum, an unknown type with a good checksum."""
    typ = rng.choice(sorted(jy901.KNOWN_TYPES))
    good = jy901.encode_words(typ, [rng.randrange(-32768, 32768) for _ in range(4)])
    return [
        good, good, jy901.encode_imu_sample(_imu(rng), with_angle=rng.random() < 0.5),
        jy901.encode_pressure(rng.uniform(9e4, 1.05e5), rng.uniform(-10, 100)),
        good[:-1] + bytes((good[-1] ^ rng.randrange(1, 256),)),
        _with_sum8(bytes((0x55, rng.choice((0x4F, 0x5B, 0xFF, 0x00)))) + rng.randbytes(8)),
    ]


def _nlink_pieces(rng):
    ids = [str(k) for k in range(12)]
    node2 = nlink.encode_node_frame2(_ranges(rng, ids), system_time_ms=rng.randrange(1 << 32))
    bad_count = bytearray(node2[:-1])
    bad_count[118] = (bad_count[118] + rng.randrange(1, 256)) % 256
    long_len = 119 + 13 * rng.randrange(20, 256) + 1
    return [
        node2, node2, nlink.encode_tag_frame0(_ranges(rng, ids[:8])),
        node2[:-1] + bytes((node2[-1] ^ 1,)),
        _with_sum8(bad_count),                                                  # checksum good, content not
        bytes((0x55, 0x04)) + long_len.to_bytes(2, "little") + rng.randbytes(rng.randrange(0, 30)),  # false long header
        bytes((0x55, 0x04)) + rng.randbytes(2),                                 # (mostly) impossible length
        bytes((0x55, 0x01)) + rng.randbytes(rng.randrange(0, 40)),              # Tag_Frame0 header, 128 B claimed
    ]


def _envelope_pieces(rng, enc, kind):
    other = tag_frame.KIND_BASE if kind == tag_frame.KIND_TAG else tag_frame.KIND_TAG
    ids = [str(k) for k in range(6)]
    frames = []
    for _ in range(3):
        if rng.random() < 0.1:
            enc.skip_seq(rng.randrange(1, 5))
        if kind == tag_frame.KIND_TAG:
            frames.append(enc.encode(rng.randrange(1 << 32), _ranges(rng, ids) if rng.random() < 0.9 else None,
                                     _baro(rng) if rng.random() < 0.9 else None, _imu(rng) if rng.random() < 0.9 else None))
        else:
            frames.append(enc.encode(rng.randrange(1 << 32), baro=_baro(rng, "base")))
    bad_prom = list(ms5611.make_prom())
    bad_prom[7] ^= 1
    imu_bytes = bytearray(jy901.encode_imu_sample(_imu(rng)))
    imu_bytes[rng.randrange(len(imu_bytes))] ^= rng.randrange(1, 256)   # the IMU->MCU link broke one frame
    seq, t_us = rng.randrange(1 << 16), rng.randrange(1 << 32)
    content_errors = [
        tag_frame.block_prom(bad_prom) + tag_frame.block_ms5611_raw(9085466, 8569150),   # PROM CRC4 bad
        tag_frame.block_ms5611_raw(rng.randrange(1 << 24), rng.randrange(1 << 24)),       # no_prom when first
        bytes((rng.choice((0x00, 0x05, 0x7F, 0x01, 0x04)),)) + rng.randbytes(rng.randrange(0, 12)),  # bad/unknown block
        bytes((tag_frame.BLOCK_MS5611_PROM,)) + rng.randbytes(rng.randrange(0, 16)),      # short PROM block
        bytes((tag_frame.BLOCK_JY901, 1 + len(imu_bytes) // 11)) + bytes(imu_bytes),     # block longer than frame
        bytes((tag_frame.BLOCK_JY901, len(imu_bytes) // 11)) + bytes(imu_bytes),         # inner bad checksum
    ]
    crc_broken = bytearray(frames[0])
    crc_broken[rng.randrange(2, len(crc_broken))] ^= rng.randrange(1, 256)
    return frames + [
        tag_frame.encode_frame(kind, seq, t_us, rng.choice(content_errors)),
        tag_frame.encode_frame(other, seq, t_us, tag_frame.block_ms5611_raw(1, 2)),      # the other kind
        bytes(crc_broken),
        bytes((0xA5, kind, rng.randrange(40, 256))) + rng.randbytes(rng.randrange(0, 30)),  # false long header
    ]


def _damage(rng, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randrange(0, 4)):
        op = rng.randrange(4)
        if op == 0 and b:
            b[rng.randrange(len(b))] ^= rng.randrange(1, 256)
        elif op == 1 and b:
            i = rng.randrange(len(b))
            del b[i:i + rng.randrange(1, 12)]
        elif op == 2:
            i = rng.randrange(len(b) + 1)
            b[i:i] = rng.randbytes(rng.randrange(1, 8))
        elif b:
            i = rng.randrange(len(b))
            b[i:i] = b[i:i + rng.randrange(1, 40)]
    return bytes(b)


def _split(rng, data: bytes) -> list[bytes]:
    """Reads cut at up to 15 random points; now and then one byte per read (every NEED_MORE path)."""
    if rng.random() < BYTEWISE_FRACTION:
        return [data[k:k + 1] for k in range(len(data))]
    cuts = sorted(rng.randrange(len(data) + 1) for _ in range(rng.randrange(0, 16)))
    return [data[a:b] for a, b in zip([0] + cuts, cuts + [len(data)])]


def _canon(item):
    """Everything an item says, with exact float reprs (records compare by identity or miss NaN)."""
    def plain(v):
        if isinstance(v, (dict, MappingProxyType)):
            return tuple((k, plain(x)) for k, x in v.items())
        if isinstance(v, (tuple, list)):
            return tuple(plain(x) for x in v)
        return repr(v)
    return type(item).__name__, tuple((f.name, plain(getattr(item, f.name))) for f in dataclasses.fields(item))


# ------------------------------------------------------------------------------ the differential test


def _make(protocol, rng):
    amap = {"0": "A", "3": "D", "7": "H"} if rng.random() < 0.5 else None
    if protocol == "jy901":
        return _OldJy901(), Jy901Parser()
    if protocol == "nlink":
        return _OldNlink(anchor_map=amap), NlinkParser(anchor_map=amap)
    headers = rng.random() < 0.5
    if protocol == "tag":
        return _OldTag(anchor_map=amap, emit_headers=headers), TagFrameParser(anchor_map=amap, emit_headers=headers)
    return _OldBase(emit_headers=headers), BaseFrameParser(emit_headers=headers)


@functools.lru_cache(maxsize=1)
def _pools() -> dict[str, list[list[bytes]]]:
    """POOL_SIZE sets of pieces per protocol, built once (encoding, not parsing, is the slow part)."""
    rng = random.Random(20260101)
    tag_enc, base_enc = TagEncoder(prom_every=3), BaseEncoder(prom_every=3)
    makers = {
        "jy901": lambda: _jy901_pieces(rng),
        "nlink": lambda: _nlink_pieces(rng),
        "tag": lambda: _envelope_pieces(rng, tag_enc, tag_frame.KIND_TAG),
        "base": lambda: _envelope_pieces(rng, base_enc, tag_frame.KIND_BASE),
    }
    return {p: [make() for _ in range(POOL_SIZE)] for p, make in makers.items()}


@pytest.mark.parametrize("protocol", ["jy901", "nlink", "tag", "base"])
def test_scanner_reproduces_the_old_feed_loops_exactly(protocol):
    rng = random.Random(zlib.crc32(b"binary-scanner/" + protocol.encode()))
    pools = _pools()
    foreign = [p for p in pools if p != protocol]
    kinds_seen: set[str] = set()
    items_seen = 0
    t_ns = 0
    for case in range(N_CASES):
        if case % CASES_PER_PARSER == 0:
            old, new = _make(protocol, rng)
        own = rng.choice(pools[protocol])
        parts = [rng.choice(own) for _ in range(rng.randrange(1, 7))]
        if rng.random() < 0.3:
            parts.append(rng.choice(rng.choice(pools[rng.choice(foreign)])))
        if rng.random() < 0.3:
            parts.append(rng.randbytes(rng.randrange(1, 24)))
        rng.shuffle(parts)
        data = b"".join(parts)
        if rng.random() < 0.5:
            data = _damage(rng, data)
        for chunk in _split(rng, data):
            t_ns += 1
            want, got = old.feed(chunk, t_ns), new.feed(chunk, t_ns)
            assert [_canon(x) for x in got] == [_canon(x) for x in want], (protocol, case, chunk)
            assert bytes(new._buf) == bytes(old._buf)
            items_seen += len(got)
            kinds_seen.update(x.kind if isinstance(x, ParseErrorEvent) else type(x).__name__ for x in got)
        assert new.stats == old.stats, (protocol, case)
    # the streams exercised every path: accepted frames, skipped bytes, bad checksums, bad frames
    assert {SKIPPED, BAD_CHECKSUM} <= kinds_seen and items_seen > N_CASES
    if protocol != "jy901":  # a JY901 frame has no content that can be rejected
        assert BAD_FRAME in kinds_seen
    assert kinds_seen & {"Jy901Frame", "RangeFrame", "BaroSample"}


# ------------------------------------------------------------------------------ the scanner itself


def _toy_length(buf, i, n):
    """Toy protocol: `0x7E, len, payload[len], sum8`; a len byte of 0xFF is not a frame (not a kind),
    0xFE announces an impossible length."""
    return NOT_A_FRAME if buf[i + 1] == 0xFE else 2 + buf[i + 1] + 1


TOY_LENS = frozenset(range(0xFF))


class _Toy(FrameScanner):
    protocol = "toy"
    framing = Framing(sync=0x7E, kinds=TOY_LENS, header_len=2, frame_length=_toy_length, checksum=BYTE_SUM,
                      checksum_detail=lambda buf, i, n: "sum")

    def decode(self, buf, i, length, t_ns):
        payload = bytes(buf[i + 2:i + 2 + buf[i + 1]])
        if payload == b"no":
            raise Reject(BAD_FRAME, "refused")
        return [payload]


def _toy(payload: bytes) -> bytes:
    return _with_sum8(bytes((0x7E, len(payload))) + payload)


def test_scanner_contract_on_a_toy_protocol():
    p = _Toy()
    stream = b"xx" + _toy(b"no") + b"\x7e\xff\x7e\xfe" + _toy(b"a")[:-1] + b"\x00" + _toy(b"b")
    out = p.feed(stream, 5)
    kinds = [(x.kind, x.n_bytes, x.detail) if isinstance(x, ParseErrorEvent) else x for x in out]
    # the refused frame and the bad checksum each cost one byte; skipped bytes are reported once,
    # just before the next accepted frame
    assert kinds == [(BAD_FRAME, 0, "refused"), (BAD_CHECKSUM, 0, "sum"), (SKIPPED, 2 + 5 + 4 + 4, "no frame header"), b"b"]
    assert (p.stats.frames, p.stats.bad_frame, p.stats.bad_checksum, p.stats.skipped_bytes) == (1, 1, 1, 15)


def test_false_header_announcing_a_long_frame_does_not_stall_a_real_one():
    p = _Toy()
    # 0x7E 0xF0 announces 243 bytes; the real frame right behind it is decoded without waiting for them
    out = p.feed(b"\x7e\xf0" + _toy(b"real"), 0)
    assert out[-1] == b"real" and out[0].kind == SKIPPED and out[0].n_bytes == 2
    # without a complete valid frame behind it, the candidate is held (it may be real)
    assert p.feed(b"\x7e\xf0abc", 1) == [] and bytes(p._buf) == b"\x7e\xf0abc"
    p.reset()
    assert bytes(p._buf) == b""


def test_need_more_holds_bytes_across_reads():
    p = _Toy()
    frame = _toy(b"split")
    got = [x for k in range(len(frame)) for x in p.feed(frame[k:k + 1], k)]
    assert got == [b"split"] and p.stats.skipped_bytes == 0


def test_two_byte_checksum_is_little_endian_and_covers_from_start():
    """A CRC-style checksum: covers bytes 1.. (not the sync), stored low byte first."""
    crc = Checksum(compute=lambda b: sum(b) * 7, start=1, size=2, mask=0xFFFF)

    class Wide(_Toy):
        framing = Framing(sync=0x7E, kinds=TOY_LENS, header_len=2, frame_length=lambda buf, i, n: 2 + buf[i + 1] + 2,
                          checksum=crc, checksum_detail=lambda buf, i, n: "crc")

    body = bytes((0x7E, 3)) + b"abc"
    good = body + crc.of(body[1:]).to_bytes(2, "little")
    out = Wide().feed(good + body + crc.of(body[1:]).to_bytes(2, "big"), 0)
    assert out[0] == b"abc" and [x.kind for x in out[1:]] == [BAD_CHECKSUM, SKIPPED]
    with pytest.raises(ValueError):
        Checksum(compute=sum, start=0, size=4, mask=0xFFFFFFFF)
