"""Tag and base frames: envelope literal, CRC, blocks, PROM handling, encoders, corruption target."""
from __future__ import annotations

import random

import pytest

from firmware_io.corrupt import corrupt_fraction, split_reads
from firmware_io.errors import ParseErrorEvent
from firmware_io.parsers import ms5611, tag_frame
from firmware_io.parsers.ms5611_lines import Ms5611Prom
from firmware_io.parsers.tag_frame import BaseEncoder, BaseFrameParser, TagEncoder, TagFrameHeader, TagFrameParser
from firmware_io.records import BaroSample, ImuSample, RangeFrame


def test_crc16_check_value():
    assert tag_frame.crc16(b"123456789") == 0x29B1


def test_envelope_byte_literal():
    # empty tag frame, seq 0x0102, t_us 0x0A0B0C0D: CRC over 00 02 01 0D 0C 0B 0A
    frame = tag_frame.encode_frame(tag_frame.KIND_TAG, 0x0102, 0x0A0B0C0D, b"")
    crc = tag_frame.crc16(bytes.fromhex("00 02 01 0D 0C 0B 0A"))
    assert frame == bytes.fromhex("A5 5A 00 02 01 0D 0C 0B 0A") + crc.to_bytes(2, "little")
    (h,) = TagFrameParser(emit_headers=True).feed(frame, 1)
    assert h == TagFrameHeader(1, "tag", 0x0102, 0x0A0B0C0D, 0)


def test_uwb_block_literal():
    payload = bytes.fromhex("01 02" "00 DC050000 A1" "03 F6FFFFFF 00")  # A0 1.5 m rssi -80.5, A3 -0.01 m
    (f,) = TagFrameParser().feed(tag_frame.encode_frame(tag_frame.KIND_TAG, 5, 0, payload), 2)
    assert dict(f.ranges_m) == {"0": 1.5, "3": -0.01} and dict(f.rssi_dbm) == {"0": -80.5} and f.seq == 5


def test_prom_then_raw_gives_datasheet_pressure_and_no_prom_before():
    prom = ms5611.make_prom()
    raw = tag_frame.block_ms5611_raw(ms5611.DATASHEET_D1, ms5611.DATASHEET_D2)
    p = BaseFrameParser()
    (ev,) = p.feed(tag_frame.encode_frame(tag_frame.KIND_BASE, 0, 0, raw), 0)
    assert isinstance(ev, ParseErrorEvent) and ev.kind == "no_prom"
    items = p.feed(tag_frame.encode_frame(tag_frame.KIND_BASE, 1, 0, tag_frame.block_prom(prom) + raw), 0)
    assert isinstance(items[0], Ms5611Prom)
    assert isinstance(items[1], BaroSample) and items[1].location == "base" and int(items[1].pressure_pa) == 100009


def test_kind_and_block_rules():
    # a tag frame is not a base frame, and a base frame may not carry UWB blocks
    tag = tag_frame.encode_frame(tag_frame.KIND_TAG, 0, 0, b"")
    assert BaseFrameParser().feed(tag, 0)[0].kind == "skipped_bytes"
    p = BaseFrameParser()
    p.feed(tag_frame.encode_frame(tag_frame.KIND_BASE, 0, 0, bytes.fromhex("01 00")), 0)
    assert p.stats.bad_frame == 1 and p.stats.frames == 0
    p = TagFrameParser()
    p.feed(tag_frame.encode_frame(tag_frame.KIND_TAG, 0, 0, bytes.fromhex("04 02") + bytes(11)), 0)
    assert p.stats.bad_frame == 1


def _epoch(i):
    ranges = RangeFrame(t_ns=0, ranges_m={str(k): 1.0 + i / 1000.0 + k for k in range(4)})
    baro = BaroSample(t_ns=0, location="tag", pressure_pa=100000.0 + i * 0.1, temp_c=24.0)
    imu = ImuSample(t_ns=0, acc_mps2=(0.1, 0.2, 9.8), gyro_radps=(0.01, 0.02, 0.03), quat_wxyz=(1.0, 0.0, 0.0, 0.0))
    return ranges, baro, imu


def test_encoder_round_trip_through_split_reads():
    enc = TagEncoder(prom_every=5)
    stream = b"".join(enc.encode(i * 50000, *_epoch(i)) for i in range(20))
    p = TagFrameParser()
    out = [x for c in split_reads(stream, random.Random(3), 17) for x in p.feed(c, 0)]
    ranges = [x for x in out if isinstance(x, RangeFrame)]
    baros = [x for x in out if isinstance(x, BaroSample)]
    imus = [x for x in out if isinstance(x, ImuSample)]
    assert [r.seq for r in ranges] == list(range(20)) == [b.seq for b in baros] == [m.seq for m in imus]
    for i, (r, b) in enumerate(zip(ranges, baros)):
        assert dict(r.ranges_m) == pytest.approx(dict(_epoch(i)[0].ranges_m))
        assert b.pressure_pa == pytest.approx(100000.0 + i * 0.1, abs=0.05)
    assert sum(isinstance(x, Ms5611Prom) for x in out) == 4
    assert not any(isinstance(x, ParseErrorEvent) for x in out)


def test_base_encoder_seq_gap():
    enc = BaseEncoder()
    a = enc.encode(0, baro=BaroSample(0, "base", 99000.0, 21.0))
    enc.skip_seq(3)
    b = enc.encode(1, baro=BaroSample(0, "base", 99000.0, 21.0))
    seqs = [x.seq for x in BaseFrameParser().feed(a + b, 0) if isinstance(x, BaroSample)]
    assert seqs == [0, 4]


def test_one_percent_corruption_target_and_no_corrupted_frame_accepted():
    rng = random.Random(5)
    enc = TagEncoder(prom_every=1)  # every frame self-contained so any untouched frame is decodable
    frames = [enc.encode(i, *_epoch(i)) for i in range(1500)]
    lengths = [len(f) for f in frames]
    data, touched = corrupt_fraction(b"".join(frames), rng, 0.01)
    starts, s = [], 0
    for n in lengths:
        starts.append(s)
        s += n
    hit = {k for k in range(len(frames)) if any(j in touched for j in range(starts[k], starts[k] + lengths[k]))}
    p = TagFrameParser(emit_headers=True)
    headers = [x for c in split_reads(data, rng, 120) for x in p.feed(c, 0) if isinstance(x, TagFrameHeader)]
    seqs = [h.seq for h in headers]
    assert not set(seqs) & hit, "a corrupted frame was accepted"
    assert len(set(seqs)) >= 0.98 * (len(frames) - len(hit))
