"""Nooploop LinkTrack NLink frames (NLink protocol V1.3; layouts as in nooploop-dev/nlink_unpack).

Both frames start `0x55, function mark` and end with a byte-sum checksum (low byte of the sum of all
preceding bytes); multi-byte fields are little-endian, distances are signed 24-bit in mm.

* **Tag_Frame0** (mark 0x01, fixed 128 bytes, LinkTrack tag in LP mode): id, role, pos/vel (int24),
  `dis_arr[8]` (int24 mm: ranges to anchors A0..A7), gyro/acc (float32), angle, quaternion, times,
  voltage. A zero distance means that anchor was not ranged in this epoch and is left out.
* **Node_Frame2** (mark 0x04, variable length, DR/DT mode): header 119 bytes with a u16 frame length at
  offset 2 and `valid_node_count` at offset 118, then per node 13 bytes `role, id, dis(int24 mm),
  fp_rssi, rx_rssi (u8, value / -2 = dBm; rx_rssi is kept), system_time(u32), reserved(2)`, then the checksum.

Offsets used (bytes): Tag_Frame0: id 2, role 3, dis_arr 22..45, local_time 108, system_time 112,
voltage 120; Node_Frame2: role 4, id 5, system_time 6, local_time 102, voltage 116, count 118.

Resynchronisation: a candidate header whose length is impossible or whose checksum fails costs one byte;
the search restarts right after it, over the bytes already buffered, so no good frame is lost to a
false header. `RangeFrame.seq` is None (NLink frames carry times, not sequence numbers).
"""
from __future__ import annotations

import struct
from typing import Mapping

from firmware_io.errors import BAD_CHECKSUM, BAD_FRAME, ParseError, ParseErrorEvent
from firmware_io.parsers import anchors
from firmware_io.parsers.base import ParserStats, skipped
from firmware_io.records import RangeFrame

PROTOCOL = "nlink"
HEADER = 0x55
TAG_FRAME0 = 0x01
NODE_FRAME2 = 0x04
TAG_FRAME0_LEN = 128
NODE2_FIXED = 119
NODE2_NODE = 13
NODE2_MAX_NODES = 255
NODE2_MAX_LEN = NODE2_FIXED + NODE2_NODE * NODE2_MAX_NODES + 1


def _i24(b: bytes | bytearray, i: int) -> int:
    v = b[i] | b[i + 1] << 8 | b[i + 2] << 16
    return v - (1 << 24) if v & 0x800000 else v


def _p24(v: int) -> bytes:
    v = max(-(1 << 23), min((1 << 23) - 1, v))
    return (v & 0xFFFFFF).to_bytes(3, "little")


def _sum8(b: bytes | bytearray | memoryview) -> int:
    return sum(b) & 0xFF


def _candidate_length(buf: bytearray, k: int) -> int:
    """Frame length announced by a header at k (0 if the header or length is impossible or unknown yet)."""
    mark = buf[k + 1]
    if mark == TAG_FRAME0:
        return TAG_FRAME0_LEN
    if mark == NODE_FRAME2 and len(buf) - k >= 4:
        length = buf[k + 2] | buf[k + 3] << 8
        if NODE2_FIXED + 1 <= length <= NODE2_MAX_LEN and (length - NODE2_FIXED - 1) % NODE2_NODE == 0:
            return length
    return 0


class NlinkParser:
    """Incremental NLink parser for Tag_Frame0 and Node_Frame2; `RangeFrame`s out.

    `anchor_map` maps the device's anchor ids ("0".."255") to cell anchor names."""

    protocol = PROTOCOL

    def __init__(self, anchor_map: Mapping[str, str] | None = None, source: str = "uwb") -> None:
        self._buf = bytearray()
        self.stats = ParserStats()
        self.anchor_map = dict(anchor_map or {})
        self.source = source

    def feed(self, data: bytes, t_ns: int) -> list[object]:
        buf = self._buf
        buf += data
        out: list[object] = []
        n = len(buf)
        i = 0
        skip = 0
        stats = self.stats
        while True:
            j = buf.find(HEADER, i)
            if j < 0:
                skip += n - i
                i = n
                break
            skip += j - i
            i = j
            if n - i < 2:
                break
            mark = buf[i + 1]
            if mark == TAG_FRAME0:
                length = TAG_FRAME0_LEN
            elif mark == NODE_FRAME2:
                if n - i < 4:
                    break
                length = buf[i + 2] | buf[i + 3] << 8
                if length < NODE2_FIXED + 1 or length > NODE2_MAX_LEN or (length - NODE2_FIXED - 1) % NODE2_NODE:
                    skip += 1
                    i += 1
                    continue
            else:
                skip += 1
                i += 1
                continue
            if n - i < length:
                # A false header can announce a long frame and stall a real one behind it until that
                # many bytes arrive. If a complete, checksum-valid frame starts later in the buffer,
                # the candidate here cannot be real (frames do not overlap): skip to that one.
                k = self._next_complete(i + 1)
                if k < 0:
                    break
                skip += k - i
                i = k
                continue
            frame = buf[i:i + length]
            if _sum8(memoryview(frame)[:-1]) != frame[-1]:
                stats.bad_checksum += 1
                out.append(ParseErrorEvent(t_ns, PROTOCOL, BAD_CHECKSUM, 0, f"mark 0x{mark:02x} length {length}"))
                skip += 1
                i += 1
                continue
            rec = self._decode(frame, mark, t_ns)
            if rec is None:
                stats.bad_frame += 1
                out.append(ParseErrorEvent(t_ns, PROTOCOL, BAD_FRAME, 0, "node count does not match length"))
                skip += 1
                i += 1
                continue
            if skip:
                stats.skipped_bytes += skip
                out.append(skipped(PROTOCOL, t_ns, skip))
                skip = 0
            out.append(rec)
            stats.frames += 1
            i += length
        del buf[:i]
        if skip:
            stats.skipped_bytes += skip
            out.append(skipped(PROTOCOL, t_ns, skip))
        return out

    def _next_complete(self, start: int) -> int:
        """Offset of the first header at or after `start` that begins a complete checksum-valid frame
        within the buffer, or -1."""
        buf = self._buf
        n = len(buf)
        k = buf.find(HEADER, start)
        while 0 <= k and n - k >= 2:
            length = _candidate_length(buf, k)
            if length and n - k >= length and _sum8(memoryview(buf)[k:k + length - 1]) == buf[k + length - 1]:
                return k
            k = buf.find(HEADER, k + 1)
        return -1

    def _decode(self, f: bytearray, mark: int, t_ns: int) -> RangeFrame | None:
        amap = self.anchor_map
        ranges: dict[str, float] = {}
        rssi: dict[str, float] = {}
        if mark == TAG_FRAME0:
            for k in range(8):
                mm = _i24(f, 22 + 3 * k)
                if mm != 0:
                    ranges[anchors.name(str(k), amap)] = mm / 1000.0
            return RangeFrame(t_ns=t_ns, ranges_m=ranges, source=self.source)
        count = f[118]
        if NODE2_FIXED + NODE2_NODE * count + 1 != len(f):
            return None
        for k in range(count):
            o = NODE2_FIXED + NODE2_NODE * k
            name = anchors.name(str(f[o + 1]), amap)
            ranges[name] = _i24(f, o + 2) / 1000.0
            if f[o + 6]:  # rx_rssi; 0 would be 0 dBm, which no UWB receiver reports: taken as absent
                rssi[name] = f[o + 6] / -2.0
        return RangeFrame(t_ns=t_ns, ranges_m=ranges, rssi_dbm=rssi, source=self.source)


def decode_frame(frame: bytes, t_ns: int = 0, anchor_map: Mapping[str, str] | None = None) -> RangeFrame:
    """Decode exactly one NLink frame; `ParseError` if it is not one."""
    p = NlinkParser(anchor_map)
    items = p.feed(frame, t_ns)
    recs = [x for x in items if isinstance(x, RangeFrame)]
    if len(recs) != 1 or p.stats.skipped_bytes or p._buf:
        raise ParseError(f"nlink: not exactly one valid frame ({len(frame)} bytes)")
    return recs[0]


# ---------------------------------------------------------------------------------------------- encoders


def _ids_mm(frame: RangeFrame, anchor_map: Mapping[str, str] | None) -> list[tuple[int, int, float | None]]:
    out = []
    for anchor, r in frame.ranges_m.items():
        dev = anchors.device_id(anchor, anchor_map)
        try:
            i = int(dev)
        except ValueError:
            raise ParseError(f"nlink: anchor {anchor!r} has no numeric device id (give anchor_map)") from None
        if not 0 <= i <= 255:
            raise ParseError(f"nlink: anchor id {i} outside 0..255")
        out.append((i, int(round(r * 1000.0)), frame.rssi_dbm.get(anchor)))
    return out


def encode_node_frame2(frame: RangeFrame, *, node_id: int = 0, system_time_ms: int = 0,
                       local_time_ms: int = 0, voltage_v: float = 5.0,
                       anchor_map: Mapping[str, str] | None = None) -> bytes:
    """The Node_Frame2 a LinkTrack tag sends for `frame` (ranges rounded to mm, RSSI to 0.5 dB;
    a missing RSSI is sent as 0 dBm). Position, velocity and IMU fields are zero."""
    nodes = _ids_mm(frame, anchor_map)
    length = NODE2_FIXED + NODE2_NODE * len(nodes) + 1
    head = bytearray(NODE2_FIXED)
    head[0], head[1] = HEADER, NODE_FRAME2
    struct.pack_into("<H", head, 2, length)
    head[4], head[5] = 2, node_id & 0xFF  # role 2 = tag
    struct.pack_into("<I", head, 6, system_time_ms & 0xFFFFFFFF)
    struct.pack_into("<I", head, 102, local_time_ms & 0xFFFFFFFF)
    struct.pack_into("<H", head, 116, int(round(voltage_v * 1000.0)) & 0xFFFF)
    head[118] = len(nodes)
    body = bytearray(head)
    for i, mm, rssi in nodes:
        r = 0 if rssi is None else max(0, min(255, int(round(-2.0 * rssi))))
        body += bytes((1, i)) + _p24(mm) + bytes((r, r)) + struct.pack("<I", system_time_ms & 0xFFFFFFFF) + b"\x00\x00"
    return bytes(body) + bytes((_sum8(body),))


def encode_tag_frame0(frame: RangeFrame, *, node_id: int = 0, system_time_ms: int = 0, local_time_ms: int = 0,
                      voltage_v: float = 5.0, anchor_map: Mapping[str, str] | None = None) -> bytes:
    """The Tag_Frame0 for `frame`: anchors 0..7 only; a range of exactly 0 mm cannot be sent (it means
    'not ranged' on the wire)."""
    body = bytearray(TAG_FRAME0_LEN - 1)
    body[0], body[1], body[2], body[3] = HEADER, TAG_FRAME0, node_id & 0xFF, 2
    for i, mm, _ in _ids_mm(frame, anchor_map):
        if i > 7:
            raise ParseError(f"nlink: Tag_Frame0 carries anchors 0..7, not {i}")
        body[22 + 3 * i:25 + 3 * i] = _p24(mm)
    struct.pack_into("<I", body, 108, local_time_ms & 0xFFFFFFFF)
    struct.pack_into("<I", body, 112, system_time_ms & 0xFFFFFFFF)
    struct.pack_into("<H", body, 120, int(round(voltage_v * 1000.0)) & 0xFFFF)
    return bytes(body) + bytes((_sum8(body),))
