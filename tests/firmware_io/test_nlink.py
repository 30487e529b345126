"""NLink Tag_Frame0 and Node_Frame2: layout, checksum, length validation, resync, encoders."""
from __future__ import annotations

import random
import struct

import pytest

from firmware_io.corrupt import corrupt_fraction, split_reads
from firmware_io.errors import ParseError
from firmware_io.parsers import nlink
from firmware_io.records import RangeFrame


def _node2_literal():
    """A Node_Frame2 with two nodes built field by field from the published layout."""
    head = bytearray(119)
    head[0:2] = b"\x55\x04"
    head[2:4] = struct.pack("<H", 119 + 2 * 13 + 1)
    head[4], head[5] = 2, 0
    head[118] = 2
    node_a = bytes([1, 0]) + (1234).to_bytes(3, "little") + bytes([160, 161]) + b"\0\0\0\0\0\0"   # 1.234 m, -80 dBm
    node_b = bytes([1, 3]) + (-5 & 0xFFFFFF).to_bytes(3, "little") + bytes([0, 0]) + b"\0\0\0\0\0\0"  # -0.005 m
    body = bytes(head) + node_a + node_b
    return body + bytes([sum(body) & 0xFF])


def test_node_frame2_byte_layout():
    f = nlink.decode_frame(_node2_literal(), 4)
    assert dict(f.ranges_m) == {"0": 1.234, "3": -0.005}
    assert dict(f.rssi_dbm) == {"0": -80.5} and f.t_ns == 4  # rx_rssi; a 0 byte means no RSSI


def test_tag_frame0_layout_and_zero_means_absent():
    body = bytearray(127)
    body[0:4] = b"\x55\x01\x00\x02"
    body[22:25] = (2500).to_bytes(3, "little")       # A0 2.5 m
    body[28:31] = (1).to_bytes(3, "little")          # A2 1 mm
    frame = bytes(body) + bytes([sum(body) & 0xFF])
    assert dict(nlink.decode_frame(frame, anchor_map={"0": "A"}).ranges_m) == {"A": 2.5, "2": 0.001}


def test_checksum_and_length_errors():
    good = _node2_literal()
    with pytest.raises(ParseError):
        nlink.decode_frame(good[:-1] + bytes([good[-1] ^ 1]))
    # count byte says 3 nodes but the length says 2 (checksum fixed up): content error
    bad = bytearray(good[:-1])
    bad[118] = 3
    bad = bytes(bad) + bytes([sum(bad) & 0xFF])
    p = nlink.NlinkParser()
    items = p.feed(bad, 0)
    assert p.stats.bad_frame == 1 and not any(isinstance(x, RangeFrame) for x in items)


def test_encoders_round_trip_and_split_reads():
    fr = RangeFrame(t_ns=0, ranges_m={"0": 1.5, "1": 2.25, "7": 30.001}, rssi_dbm={"0": -81.5})
    stream = nlink.encode_node_frame2(fr) + b"\x55\x55\x04" + nlink.encode_tag_frame0(fr)
    p = nlink.NlinkParser()
    got = [x for c in split_reads(stream, random.Random(1), 9) for x in p.feed(c, 0) if isinstance(x, RangeFrame)]
    assert len(got) == 2
    assert dict(got[0].ranges_m) == dict(fr.ranges_m) and got[0].rssi_dbm["0"] == -81.5
    assert dict(got[1].ranges_m) == dict(fr.ranges_m)
    assert p.stats.skipped_bytes == 3


def test_one_percent_corruption_target():
    """>= 98 % of untouched frames recovered. NLink protects frames with an 8-bit byte sum, so a frame hit
    by two or more errors that cancel modulo 256 passes (about 1 in 256 of the multiply-hit frames): an
    accepted frame must be bit-identical to its original or have its errors confined to such a
    cancelling set, and their number must stay within that bound. (Our tag frame uses CRC-16 to close
    this hole; its test demands zero.)"""
    rng = random.Random(2)
    frames = []
    for i in range(800):
        fr = RangeFrame(t_ns=0, ranges_m={str(k): (500 + i * 4 + k) / 1000.0 for k in range(4)})
        frames.append(nlink.encode_node_frame2(fr, system_time_ms=i))
    size = len(frames[0])
    orig = b"".join(frames)
    data, touched = corrupt_fraction(orig, rng, 0.01)
    hits = {}
    for j in touched:
        hits.setdefault(j // size, []).append(j)
    p = nlink.NlinkParser()
    got = [x for c in split_reads(data, rng, 200) for x in p.feed(c, 0) if isinstance(x, RangeFrame)]
    seen, false_accepts = set(), 0
    for g in got:
        mm = {a: round(r * 1000) for a, r in g.ranges_m.items()}
        k = (mm["0"] - 500) // 4
        if k in hits:
            false_accepts += 1
            errors = hits[k]
            assert len(errors) >= 2 and sum(data[j] - orig[j] for j in errors) % 256 == 0
        else:
            assert mm == {str(j): 500 + k * 4 + j for j in range(4)}
            seen.add(k)
    multiply_hit = sum(len(v) >= 2 for v in hits.values())
    assert false_accepts <= 2 + 3 * multiply_hit / 256
    assert len(seen) >= 0.98 * (len(frames) - len(hits))
