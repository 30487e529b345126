"""Nooploop LinkTrack NLink frames (NLink protocol V1.3; layouts as in nooploop-dev/nlink_unpack).

Both frames start `0x55, function mark` and end with a byte-sum checksum (low byte of the sum of all
preceding bytes); multi-byte fields are little-endian, distances are signed 24-bit in mm.

* **Tag_Frame0** (mark 0x01, fixed 128 bytes, LinkTrack tag in LP mode): id, role, pos/vel (int24),
  `dis_arr[8]` (int24 mm: ranges to anchors A0..A7), gyro/acc (float32), angle, quaternion, times,
  voltage. A zero distance means that anchor was not ranged in this epoch and is left out.
* **Node_Frame2** (mark 0x04, variable length, DR/DT mode): header 119 bytes with a u16 frame length at
  offset 2 and `valid_node_count` at offset 118, then per node 13 bytes `role, id, dis(int24 mm),
  fp_rssi, rx_rssi (u8, value / -2 = dBm; rx_rssi is kept), system_time(u32), reserved(2)`, then the checksum.

The byte offsets used are the `*_AT` constants below. Resynchronisation is `binary.FrameScanner`'s: a
candidate header whose length is impossible, whose checksum fails or whose node count does not match its
length costs one byte. `RangeFrame.seq` is None (NLink frames carry times, not sequence numbers).
"""
from __future__ import annotations

import struct
from typing import Mapping

from firmware_io.errors import BAD_FRAME, ParseError
from firmware_io.parsers import anchors
from firmware_io.parsers.base import Reject
from firmware_io.parsers.binary import BYTE_SUM, NEED_MORE, NOT_A_FRAME, FrameScanner, Framing
from firmware_io.records import RangeFrame

PROTOCOL = "nlink"
HEADER = 0x55
TAG_FRAME0 = 0x01
NODE_FRAME2 = 0x04
MARK_AT = 1  # the function mark follows the header byte
ROLE_ANCHOR, ROLE_TAG = 1, 2
MM_PER_M = 1000.0
MV_PER_V = 1000.0
RSSI_PER_DBM = -2.0  # an RSSI byte is the level in dBm times -2

# Tag_Frame0: fixed length; byte offsets of the fields used
TAG_FRAME0_LEN = 128
TAG0_ANCHORS = 8  # dis_arr: int24 mm to anchors 0..7
TAG0_ID_AT, TAG0_ROLE_AT, TAG0_DIS_AT = 2, 3, 22
TAG0_LOCAL_TIME_AT, TAG0_SYSTEM_TIME_AT, TAG0_VOLTAGE_AT = 108, 112, 120

# Node_Frame2: NODE2_FIXED header bytes, NODE2_NODE bytes per node, one checksum byte
NODE2_FIXED = 119
NODE2_NODE = 13
NODE2_MAX_NODES = 255
NODE2_MIN_LEN = NODE2_FIXED + 1
NODE2_MAX_LEN = NODE2_MIN_LEN + NODE2_NODE * NODE2_MAX_NODES
NODE2_LENGTH_AT, NODE2_ROLE_AT, NODE2_ID_AT, NODE2_SYSTEM_TIME_AT = 2, 4, 5, 6
NODE2_LOCAL_TIME_AT, NODE2_VOLTAGE_AT, NODE2_COUNT_AT = 102, 116, 118
# offsets inside one node: role, id, dis (int24 mm), fp_rssi, rx_rssi, system_time (u32), 2 reserved
NODE_ROLE_AT, NODE_ID_AT, NODE_DIS_AT, NODE_FP_RSSI_AT, NODE_RX_RSSI_AT, NODE_SYSTEM_TIME_AT = 0, 1, 2, 5, 6, 7


def _i24(b: bytes | bytearray, i: int) -> int:
    v = b[i] | b[i + 1] << 8 | b[i + 2] << 16
    return v - (1 << 24) if v & 0x800000 else v


def _p24(v: int) -> bytes:
    v = max(-(1 << 23), min((1 << 23) - 1, v))
    return (v & 0xFFFFFF).to_bytes(3, "little")


def _node2_length_ok(length: int) -> bool:
    """A Node_Frame2 length field is possible: fixed part, whole 13-byte nodes, checksum byte."""
    return NODE2_MIN_LEN <= length <= NODE2_MAX_LEN and (length - NODE2_MIN_LEN) % NODE2_NODE == 0


def _frame_length(buf: bytearray, i: int, n: int) -> int:
    if buf[i + MARK_AT] == TAG_FRAME0:
        return TAG_FRAME0_LEN
    if n - i < NODE2_LENGTH_AT + 2:
        return NEED_MORE
    length = buf[i + NODE2_LENGTH_AT] | buf[i + NODE2_LENGTH_AT + 1] << 8
    return length if _node2_length_ok(length) else NOT_A_FRAME


def _checksum_detail(buf: bytearray, i: int, length: int) -> str:
    return f"mark 0x{buf[i + MARK_AT]:02x} length {length}"


FRAMING = Framing(sync=HEADER, kinds=frozenset((TAG_FRAME0, NODE_FRAME2)), header_len=MARK_AT + 1,
                  frame_length=_frame_length, checksum=BYTE_SUM, checksum_detail=_checksum_detail)


class NlinkParser(FrameScanner):
    """Incremental NLink parser for Tag_Frame0 and Node_Frame2; `RangeFrame`s out.

    `anchor_map` maps the device's anchor ids ("0".."255") to cell anchor names."""

    protocol = PROTOCOL
    framing = FRAMING

    def __init__(self, anchor_map: Mapping[str, str] | None = None, source: str = "uwb") -> None:
        super().__init__()
        self.anchor_map = dict(anchor_map or {})
        self.source = source

    def decode(self, buf: bytearray, i: int, length: int, t_ns: int) -> list[object]:
        amap = self.anchor_map
        ranges: dict[str, float] = {}
        if buf[i + MARK_AT] == TAG_FRAME0:
            for k in range(TAG0_ANCHORS):
                mm = _i24(buf, i + TAG0_DIS_AT + 3 * k)
                if mm != 0:
                    ranges[anchors.name(str(k), amap)] = mm / MM_PER_M
            return [RangeFrame(t_ns=t_ns, ranges_m=ranges, source=self.source)]
        count = buf[i + NODE2_COUNT_AT]
        if NODE2_MIN_LEN + NODE2_NODE * count != length:
            raise Reject(BAD_FRAME, "node count does not match length")
        rssi: dict[str, float] = {}
        for k in range(count):
            o = i + NODE2_FIXED + NODE2_NODE * k
            name = anchors.name(str(buf[o + NODE_ID_AT]), amap)
            ranges[name] = _i24(buf, o + NODE_DIS_AT) / MM_PER_M
            rx_rssi = buf[o + NODE_RX_RSSI_AT]
            if rx_rssi:  # 0 would be 0 dBm, which no UWB receiver reports: taken as absent
                rssi[name] = rx_rssi / RSSI_PER_DBM
        return [RangeFrame(t_ns=t_ns, ranges_m=ranges, rssi_dbm=rssi, source=self.source)]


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
        out.append((i, int(round(r * MM_PER_M)), frame.rssi_dbm.get(anchor)))
    return out


def encode_node_frame2(frame: RangeFrame, *, node_id: int = 0, system_time_ms: int = 0,
                       local_time_ms: int = 0, voltage_v: float = 5.0,
                       anchor_map: Mapping[str, str] | None = None) -> bytes:
    """The Node_Frame2 a LinkTrack tag sends for `frame` (ranges rounded to mm, RSSI to 0.5 dB;
    a missing RSSI is sent as 0 dBm). Position, velocity and IMU fields are zero."""
    nodes = _ids_mm(frame, anchor_map)
    length = NODE2_MIN_LEN + NODE2_NODE * len(nodes)
    body = bytearray(NODE2_FIXED)
    body[0], body[MARK_AT] = HEADER, NODE_FRAME2
    struct.pack_into("<H", body, NODE2_LENGTH_AT, length)
    body[NODE2_ROLE_AT], body[NODE2_ID_AT] = ROLE_TAG, node_id & 0xFF
    struct.pack_into("<I", body, NODE2_SYSTEM_TIME_AT, system_time_ms & 0xFFFFFFFF)
    struct.pack_into("<I", body, NODE2_LOCAL_TIME_AT, local_time_ms & 0xFFFFFFFF)
    struct.pack_into("<H", body, NODE2_VOLTAGE_AT, int(round(voltage_v * MV_PER_V)) & 0xFFFF)
    body[NODE2_COUNT_AT] = len(nodes)
    for i, mm, rssi in nodes:
        node = bytearray(NODE2_NODE)
        node[NODE_ROLE_AT], node[NODE_ID_AT] = ROLE_ANCHOR, i
        node[NODE_DIS_AT:NODE_DIS_AT + 3] = _p24(mm)
        r = 0 if rssi is None else max(0, min(255, int(round(RSSI_PER_DBM * rssi))))
        node[NODE_FP_RSSI_AT] = node[NODE_RX_RSSI_AT] = r
        struct.pack_into("<I", node, NODE_SYSTEM_TIME_AT, system_time_ms & 0xFFFFFFFF)
        body += node
    return bytes(body) + bytes((BYTE_SUM.of(body),))


def encode_tag_frame0(frame: RangeFrame, *, node_id: int = 0, system_time_ms: int = 0, local_time_ms: int = 0,
                      voltage_v: float = 5.0, anchor_map: Mapping[str, str] | None = None) -> bytes:
    """The Tag_Frame0 for `frame`: anchors 0..7 only; a range of exactly 0 mm cannot be sent (it means
    'not ranged' on the wire)."""
    body = bytearray(TAG_FRAME0_LEN - 1)
    body[0], body[MARK_AT], body[TAG0_ID_AT], body[TAG0_ROLE_AT] = HEADER, TAG_FRAME0, node_id & 0xFF, ROLE_TAG
    for i, mm, _ in _ids_mm(frame, anchor_map):
        if i >= TAG0_ANCHORS:
            raise ParseError(f"nlink: Tag_Frame0 carries anchors 0..{TAG0_ANCHORS - 1}, not {i}")
        body[TAG0_DIS_AT + 3 * i:TAG0_DIS_AT + 3 * i + 3] = _p24(mm)
    struct.pack_into("<I", body, TAG0_LOCAL_TIME_AT, local_time_ms & 0xFFFFFFFF)
    struct.pack_into("<I", body, TAG0_SYSTEM_TIME_AT, system_time_ms & 0xFFFFFFFF)
    struct.pack_into("<H", body, TAG0_VOLTAGE_AT, int(round(voltage_v * MV_PER_V)) & 0xFFFF)
    return bytes(body) + bytes((BYTE_SUM.of(body),))
