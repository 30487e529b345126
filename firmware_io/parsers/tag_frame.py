"""This project's wire format for the hand tag (UWB + MS5611 + JY901 on one UART) and the base barometer.

The paper's tag protocol ("LinkPG3.9") is not public; this is the one we define for the tag's
microcontroller. One frame per measurement epoch (20 Hz), little-endian:

    offset  size  field
    0       1     sync 0xA5
    1       1     kind 0x5A = tag frame, 0x5B = base frame
    2       1     len: payload bytes that follow the header (0..255)
    3       2     seq: per-device frame counter, +1 per frame, wraps at 2^16 (the watchdog sees gaps)
    5       4     t_us: microcontroller clock (microseconds, wraps at 2^32) at the epoch's first sample
    9       len   payload: blocks, each `block type (1 byte)` + its body
    9+len   2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected) over bytes 2 .. 8+len

Blocks:

    0x01 UWB ranges   n (1), then n x [anchor id (1), range mm (int32), rssi (1: -2*dBm, 0 = unknown)]
    0x02 MS5611 raw   D1 (3, uint24), D2 (3, uint24)
    0x03 MS5611 PROM  8 x uint16 (words 0..7 as read; CRC4 in word 7's low nibble)
    0x04 JY901        n (1), then n x 11 bytes: the IMU's own frames verbatim (their checksums kept)

A base frame carries only 0x02 and 0x03 blocks. The sender includes a PROM block in the first frame
and then every `prom_every` frames, so a receiver that joins late decodes after at most that many.

Why this layout: CRC-16 detects every error burst up to 16 bits and all 1- and 2-bit errors in frames
this short, where the JY901/NLink byte sums miss compensating errors; the CRC covers `len` so a
corrupted length cannot pass; the two-byte sync makes false starts rare, and a failed candidate costs
one byte (the search resumes inside it, so a good frame behind a broken one is never lost). Raw D1/D2
and the PROM travel instead of compensated pressure so replay recomputes pressure exactly.

Records out: `RangeFrame` (seq = frame seq; anchor names = `str(id)` or `anchor_map`), `BaroSample`
(location "tag" or "base", seq = frame seq), `ImuSample` (the JY901 frames of one tag frame are one
instant: they are assembled and closed at the end of the frame), `Ms5611Prom` when a PROM block is
accepted. All carry the receive `t_ns` of the read that completed the frame.
"""
from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass
from typing import Mapping

from firmware_io.errors import BAD_FRAME, BAD_PROM, NO_PROM, ParseError, ParseErrorEvent
from firmware_io.parsers import anchors, jy901, ms5611
from firmware_io.parsers.base import Reject
from firmware_io.parsers.binary import Checksum, FrameScanner, Framing
from firmware_io.parsers.ms5611_lines import Ms5611Prom
from firmware_io.records import BaroSample, ImuSample, RangeFrame

SYNC = 0xA5
KIND_TAG = 0x5A
KIND_BASE = 0x5B
KIND_AT = 1  # byte offsets in the header
LEN_AT = 2   # the CRC covers the frame from here to the CRC
HEADER_LEN = 9
CRC_LEN = 2
MAX_PAYLOAD = 255
SEQ_MODULUS = 1 << 16   # the frame counter wraps here
CRC16_INIT = 0xFFFF

BLOCK_UWB = 0x01
BLOCK_MS5611_RAW = 0x02
BLOCK_MS5611_PROM = 0x03
BLOCK_JY901 = 0x04
UWB_ENTRY_LEN = 6       # anchor id (1), range mm (int32), rssi (1)
MS5611_RAW_LEN = 6      # D1, D2 (uint24 each)
MS5611_PROM_LEN = 16    # 8 x uint16
MM_PER_M = 1000.0
RSSI_PER_DBM = -2.0     # an RSSI byte is the level in dBm times -2; 0 = unknown

_HEAD = struct.Struct("<BBBHI")  # sync, kind, len, seq, t_us
_PROM = struct.Struct("<8H")


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (check value of b"123456789" is 0x29B1). binascii.crc_hqx is this CRC in C."""
    return binascii.crc_hqx(data, CRC16_INIT)


@dataclass(frozen=True)
class TagFrameHeader:
    """Envelope of one accepted frame (for `decode` and diagnostics)."""

    t_ns: int
    kind: str
    seq: int
    device_t_us: int
    payload_len: int

    def as_dict(self) -> dict[str, object]:
        return {"record": "TagFrameHeader", "t_ns": self.t_ns, "kind": self.kind, "seq": self.seq,
                "device_t_us": self.device_t_us, "payload_len": self.payload_len}


_CRC = Checksum(compute=crc16, start=LEN_AT, size=CRC_LEN, mask=0xFFFF)


def _crc_detail(buf: bytearray, i: int, length: int) -> str:
    return "CRC-16 mismatch"


def _frame_length(buf: bytearray, i: int, n: int) -> int:
    return HEADER_LEN + buf[i + LEN_AT] + CRC_LEN


def _framing(kind: int) -> Framing:
    """The envelope of frames of one kind (tag or base): sync, kind, len, ..., CRC-16."""
    return Framing(sync=SYNC, kinds=frozenset((kind,)), header_len=LEN_AT + 1, frame_length=_frame_length,
                   checksum=_CRC, checksum_detail=_crc_detail)


class TagFrameParser(FrameScanner):
    """Incremental parser of tag frames (`BaseFrameParser`: base frames).

    `emit_headers=True` also returns a `TagFrameHeader` before the records of each accepted frame (a
    diagnostic; `hrc-localizer decode` leaves it off)."""

    protocol = "tag"
    kind = KIND_TAG
    location = "tag"
    framing = _framing(KIND_TAG)

    def __init__(self, anchor_map: Mapping[str, str] | None = None, emit_headers: bool = False,
                 uwb_source: str = "uwb", baro_source: str = "baro", imu_source: str = "imu") -> None:
        super().__init__()
        self.anchor_map = dict(anchor_map or {})
        self.emit_headers = emit_headers
        self.prom: tuple[int, ...] | None = None
        self._sources = (uwb_source, baro_source, imu_source)
        self._jy = jy901.Jy901Parser()
        self._asm = jy901.Jy901Assembler(close_type=-1, source=imu_source)

    def decode(self, buf: bytearray, i: int, length: int, t_ns: int) -> list[object]:
        """The frame's blocks as records (after a `TagFrameHeader` when `emit_headers`); the whole frame
        is rejected (nothing emitted, no state changed) if any block is malformed."""
        _, _, plen, seq, t_us = _HEAD.unpack_from(buf, i)
        p = bytes(memoryview(buf)[i + HEADER_LEN:i + HEADER_LEN + plen])
        out: list[object] = []
        raw: tuple[int, int] | None = None
        prom: tuple[int, ...] | None = None
        uwb: bytes | None = None
        jy: bytes | None = None
        k = 0
        allowed = (BLOCK_MS5611_RAW, BLOCK_MS5611_PROM) if self.kind == KIND_BASE else \
            (BLOCK_UWB, BLOCK_MS5611_RAW, BLOCK_MS5611_PROM, BLOCK_JY901)
        while k < len(p):
            bt = p[k]
            k += 1
            if bt not in allowed:
                raise Reject(BAD_FRAME, f"block type 0x{bt:02x} not allowed here")
            if bt == BLOCK_MS5611_RAW:
                if k + MS5611_RAW_LEN > len(p):
                    raise Reject(BAD_FRAME, "short MS5611 raw block")
                raw = (int.from_bytes(p[k:k + 3], "little"), int.from_bytes(p[k + 3:k + 6], "little"))
                k += MS5611_RAW_LEN
            elif bt == BLOCK_MS5611_PROM:
                if k + MS5611_PROM_LEN > len(p):
                    raise Reject(BAD_FRAME, "short PROM block")
                prom = _PROM.unpack_from(p, k)
                k += MS5611_PROM_LEN
            else:
                if k >= len(p):
                    raise Reject(BAD_FRAME, "block without count")
                cnt = p[k]
                size = 1 + cnt * (UWB_ENTRY_LEN if bt == BLOCK_UWB else jy901.FRAME_LEN)
                if k + size > len(p):
                    raise Reject(BAD_FRAME, "block longer than frame")
                body = p[k + 1:k + size]
                k += size
                if bt == BLOCK_UWB:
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
            ranges: dict[str, float] = {}
            rssi: dict[str, float] = {}
            for o in range(0, len(uwb), UWB_ENTRY_LEN):
                name = anchors.name(str(uwb[o]), self.anchor_map)
                ranges[name] = int.from_bytes(uwb[o + 1:o + 5], "little", signed=True) / MM_PER_M
                if uwb[o + 5]:
                    rssi[name] = uwb[o + 5] / RSSI_PER_DBM
            out.append(RangeFrame(t_ns=t_ns, ranges_m=ranges, rssi_dbm=rssi, seq=seq, source=uwb_src))
        if raw is not None:
            if self.prom is None:
                out.append(ParseErrorEvent(t_ns, self.protocol, NO_PROM, 0, "MS5611 raw words before any valid PROM"))
            else:
                r = ms5611.compensate(self.prom, *raw)
                out.append(BaroSample(t_ns=t_ns, location=self.location, pressure_pa=r.pressure_pa,  # type: ignore[arg-type]
                                      temp_c=r.temp_c, seq=seq, source=baro_src))
        if jy is not None:
            for item in self._jy.feed(jy, t_ns):
                if isinstance(item, jy901.Jy901Frame):
                    out.extend(self._asm.push(item, seq))
                else:
                    # an IMU frame whose own checksum fails inside a CRC-good tag frame: the IMU->MCU link
                    out.append(item)
            self._jy.reset()  # a broken IMU frame must not leak into the next tag frame's block
            out.extend(self._asm.flush())
        if self.emit_headers:
            out.insert(0, TagFrameHeader(t_ns, self.location, seq, t_us, plen))
        return out


class BaseFrameParser(TagFrameParser):
    """The base barometer's frames: same envelope, kind 0x5B, MS5611 blocks only."""

    protocol = "base"
    kind = KIND_BASE
    location = "base"
    framing = _framing(KIND_BASE)


# ---------------------------------------------------------------------------------------------- encoders


def encode_frame(kind: int, seq: int, t_us: int, payload: bytes) -> bytes:
    """One frame around an already-built payload."""
    if len(payload) > MAX_PAYLOAD:
        raise ParseError(f"tag frame payload is at most {MAX_PAYLOAD} bytes, got {len(payload)}")
    body = _HEAD.pack(SYNC, kind, len(payload), seq % SEQ_MODULUS, t_us & 0xFFFFFFFF) + payload
    return body + crc16(body[2:]).to_bytes(2, "little")


def block_uwb(frame: RangeFrame, anchor_map: Mapping[str, str] | None = None) -> bytes:
    out = bytearray((BLOCK_UWB, len(frame.ranges_m)))
    for anchor, r in frame.ranges_m.items():
        dev = anchors.device_id(anchor, anchor_map)
        try:
            aid = int(dev)
        except ValueError:
            raise ParseError(f"tag frame: anchor {anchor!r} has no numeric id 0..255 (give anchor_map)") from None
        if not 0 <= aid <= 255:
            raise ParseError(f"tag frame: anchor id {aid} outside 0..255")
        mm = max(-(1 << 31), min((1 << 31) - 1, int(round(r * MM_PER_M))))
        rssi = frame.rssi_dbm.get(anchor)
        out += bytes((aid,)) + mm.to_bytes(4, "little", signed=True)
        out.append(0 if rssi is None else max(0, min(255, int(round(RSSI_PER_DBM * rssi)))))
    return bytes(out)


def block_ms5611_raw(d1: int, d2: int) -> bytes:
    return bytes((BLOCK_MS5611_RAW,)) + (d1 & 0xFFFFFF).to_bytes(3, "little") + (d2 & 0xFFFFFF).to_bytes(3, "little")


def block_prom(prom: tuple[int, ...] | list[int]) -> bytes:
    return bytes((BLOCK_MS5611_PROM,)) + _PROM.pack(*prom)


def block_jy901(frames: bytes) -> bytes:
    if len(frames) % jy901.FRAME_LEN:
        raise ParseError("tag frame: JY901 block takes whole 11-byte frames")
    return bytes((BLOCK_JY901, len(frames) // jy901.FRAME_LEN)) + frames


class TagEncoder:
    """The tag microcontroller, simulated: one call per epoch gives that epoch's frame bytes.

    `encode(t_us, ranges=..., baro=..., imu=...)` packs whatever is given (each may be None); the sequence
    number advances by one per frame (`skip_seq(k)` simulates k frames lost before the UART). Barometer
    samples are turned back into the raw D1/D2 words this PROM would produce (`ms5611.raw_words_for`),
    so the parser's compensation recovers `pressure_pa` to about 0.02 Pa. A PROM block goes into the
    first frame and every `prom_every` frames after it."""

    kind = KIND_TAG

    def __init__(self, prom: tuple[int, ...] | None = None, prom_every: int = 20, seq0: int = 0,
                 anchor_map: Mapping[str, str] | None = None, imu_temp_c: float = 25.0) -> None:
        self.prom = tuple(prom) if prom is not None else ms5611.make_prom()
        if not ms5611.prom_crc_ok(self.prom):
            raise ParseError("TagEncoder: PROM CRC4 is wrong (use ms5611.make_prom)")
        self.prom_every = prom_every
        self.seq = seq0 % SEQ_MODULUS
        self.anchor_map = anchor_map
        self.imu_temp_c = imu_temp_c
        self._frames_sent = 0

    def skip_seq(self, k: int = 1) -> None:
        self.seq = (self.seq + k) % SEQ_MODULUS

    def encode(self, t_us: int, ranges: RangeFrame | None = None, baro: BaroSample | None = None,
               imu: ImuSample | None = None) -> bytes:
        blocks = []
        if self.prom_every and self._frames_sent % self.prom_every == 0:
            blocks.append(block_prom(self.prom))
        if ranges is not None and self.kind == KIND_TAG:
            blocks.append(block_uwb(ranges, self.anchor_map))
        if baro is not None:
            d1, d2 = ms5611.raw_words_for(self.prom, baro.pressure_pa, 20.0 if baro.temp_c is None else baro.temp_c)
            blocks.append(block_ms5611_raw(d1, d2))
        if imu is not None and self.kind == KIND_TAG:
            blocks.append(block_jy901(jy901.encode_imu_sample(imu, temp_c=self.imu_temp_c)))
        out = encode_frame(self.kind, self.seq, t_us, b"".join(blocks))
        self.seq = (self.seq + 1) % SEQ_MODULUS
        self._frames_sent += 1
        return out


class BaseEncoder(TagEncoder):
    """The base barometer's microcontroller: `encode(t_us, baro=...)`."""

    kind = KIND_BASE
