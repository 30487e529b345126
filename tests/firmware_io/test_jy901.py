"""JY901 parser, assembler and encoder: byte literals, resync, split frames, corruption target."""
from __future__ import annotations

import math
import random
import struct

import pytest
from hypothesis import given, settings, strategies as st

from firmware_io.corrupt import corrupt_fraction, split_reads
from firmware_io.errors import ParseError, ParseErrorEvent
from firmware_io.parsers import jy901
from firmware_io.parsers.jy901 import Jy901Assembler, Jy901Frame, Jy901ImuStream, Jy901Parser
from firmware_io.records import ImuSample

# acc x=1024 (0.5 g), y=-512, z=2048 (1 g), temperature 25.00 C -- checksum by hand:
# 0x55+0x51+0x00+0x04+0x00+0xFE+0x00+0x08+0xC4+0x09 = 0x27D -> 0x7D
ACC_FRAME = bytes.fromhex("55 51 00 04 00 FE 00 08 C4 09 7D")
# gyro x=16384 (1000 deg/s), y=-16384, z=0, 4th word 0: sum 0x55+0x52+0x40+0xC0 = 0x1A7 -> 0xA7
GYRO_FRAME = bytes.fromhex("55 52 00 40 00 C0 00 00 00 00 A7")
# quaternion (1, 0, 0, 0) saturates at 32767 = 0x7FFF: sum 0x55+0x59+0xFF+0x7F = 0x22C -> 0x2C
QUAT_FRAME = bytes.fromhex("55 59 FF 7F 00 00 00 00 00 00 2C")
# pressure 101325 Pa = 0x00018BCD, height 1234 cm = 0x04D2
PRESS_FRAME = jy901.encode_frame(0x56, struct.pack("<2i", 101325, 1234))
# time 2024-05-06 07:08:09.010
TIME_FRAME = jy901.encode_frame(0x50, bytes([24, 5, 6, 7, 8, 9, 10, 0]))


def frames_only(items):
    return [x for x in items if isinstance(x, Jy901Frame)]


def test_acc_frame_byte_literal():
    (f,) = Jy901Parser().feed(ACC_FRAME, 7)
    assert f.t_ns == 7 and f.frame_type == 0x51 and f.kind == "acc"
    v = f.values()
    g = jy901.STANDARD_GRAVITY_MPS2
    assert v["acc_mps2"] == pytest.approx([0.5 * g, -0.25 * g, 1.0 * g])
    assert v["temp_c"] == pytest.approx(25.0)


def test_gyro_quat_pressure_time_angle_mag_literals():
    p = Jy901Parser()
    gyro, quat, press, tim = frames_only(p.feed(GYRO_FRAME + QUAT_FRAME + PRESS_FRAME + TIME_FRAME, 0))
    assert gyro.values()["gyro_radps"] == pytest.approx([math.radians(1000), -math.radians(1000), 0.0])
    assert quat.values()["quat_wxyz"] == pytest.approx([32767 / 32768, 0, 0, 0])
    assert press.values() == {"pressure_pa": 101325.0, "height_m": 12.34}
    assert tim.values()["time"] == {"year": 2024, "month": 5, "day": 6, "hour": 7, "minute": 8, "second": 9,
                                    "millisecond": 10}
    angle = jy901.encode_words(0x53, (16384, -8192, 32767, 0))
    mag = jy901.encode_words(0x54, (100, -200, 300, 0))
    a, m = frames_only(p.feed(angle + mag, 0))
    assert a.values()["angle_deg"] == pytest.approx([90.0, -45.0, 180.0 * 32767 / 32768])
    assert m.values()["mag_raw"] == [100, -200, 300]
    assert p.stats.frames == 6 and p.stats.bad_checksum == 0 and p.stats.skipped_bytes == 0


def test_frame_split_across_every_boundary():
    for cut in range(1, 11):
        p = Jy901Parser()
        assert p.feed(ACC_FRAME[:cut], 1) == []
        (f,) = p.feed(ACC_FRAME[cut:], 2)
        assert f.t_ns == 2 and f.payload == ACC_FRAME[2:10]


def test_bad_checksum_is_reported_and_next_frame_found():
    bad = ACC_FRAME[:10] + bytes([ACC_FRAME[10] ^ 0x01])
    items = Jy901Parser().feed(bad + GYRO_FRAME, 0)
    errors = [x for x in items if isinstance(x, ParseErrorEvent)]
    assert [x.kind for x in errors] == ["bad_checksum", "skipped_bytes"]
    assert errors[1].n_bytes == 11
    assert [f.frame_type for f in frames_only(items)] == [0x52]


def test_resync_on_header_inside_garbage_and_inside_a_truncated_frame():
    # garbage containing 0x55, then a frame cut short by a lost tail, then a good frame
    stream = b"\x00\x55\x13\x55" + ACC_FRAME[:6] + GYRO_FRAME
    p = Jy901Parser()
    frames = frames_only(p.feed(stream, 0))
    assert [f.frame_type for f in frames] == [0x52]
    assert p.stats.skipped_bytes == 4 + 6


def test_decode_frame_raises_parse_error_only():
    assert jy901.decode_frame(ACC_FRAME).frame_type == 0x51
    for bad in (ACC_FRAME[:10], b"\x54" + ACC_FRAME[1:], ACC_FRAME[:10] + b"\x00", b"\x55\x20" + ACC_FRAME[2:]):
        with pytest.raises(ParseError):
            jy901.decode_frame(bad)


def test_assembler_rule_close_on_quaternion_and_on_wrap():
    p = Jy901Parser()
    asm = Jy901Assembler()
    samples = []
    # instant 1 complete (acc, gyro, quat) -> closes on quat; instant 2 has no quat -> closes on wrap (acc)
    for t, chunk in enumerate([ACC_FRAME, GYRO_FRAME, QUAT_FRAME, ACC_FRAME, GYRO_FRAME, ACC_FRAME]):
        for f in frames_only(p.feed(chunk, 100 + t)):
            samples.extend(asm.push(f))
    assert len(samples) == 2
    s1, s2 = samples
    assert s1.t_ns == 100 and s1.quat_wxyz == pytest.approx((32767 / 32768, 0, 0, 0))
    assert s1.gyro_radps == pytest.approx((math.radians(1000), -math.radians(1000), 0))
    assert s2.t_ns == 103 and s2.quat_wxyz is None
    # the third instant is open until flushed
    (s3,) = asm.flush()
    assert s3.t_ns == 105 and s3.gyro_radps is None


def test_assembler_drops_instant_without_acc_and_uses_euler_fallback():
    asm = Jy901Assembler()
    p = Jy901Parser()
    assert [s for f in frames_only(p.feed(GYRO_FRAME + QUAT_FRAME, 0)) for s in asm.push(f)] == []
    assert asm.incomplete == 1
    angle = jy901.encode_words(0x53, (0, 0, 16384, 0))  # yaw 90 deg
    out = [s for f in frames_only(p.feed(ACC_FRAME + angle, 5)) for s in asm.push(f)] + asm.flush()
    (s,) = out
    c = math.cos(math.pi / 4)
    assert s.quat_wxyz == pytest.approx((c, 0, 0, c))


def test_encode_imu_sample_round_trip_within_one_lsb():
    s = ImuSample(t_ns=0, acc_mps2=(0.1, -9.7, 3.3), gyro_radps=(0.5, -1.0, 2.0), quat_wxyz=(0.5, 0.5, -0.5, 0.5))
    stream = Jy901ImuStream()
    (out,) = stream.feed(jy901.encode_imu_sample(s), 9)
    assert out.acc_mps2 == pytest.approx(s.acc_mps2, abs=jy901.ACC_MPS2_PER_LSB)
    assert out.gyro_radps == pytest.approx(s.gyro_radps, abs=jy901.GYRO_RADPS_PER_LSB)
    assert out.quat_wxyz == pytest.approx(s.quat_wxyz, abs=jy901.QUAT_PER_LSB)


def _numbered_frames(n, rng):
    """Frames of every type with random payloads; word 0 of int16 frames carries the index so a
    decoded frame names the original it came from."""
    types = [0x50, 0x51, 0x52, 0x53, 0x54, 0x56, 0x59]
    frames = []
    for i in range(n):
        payload = struct.pack("<H", i) + bytes(rng.randrange(256) for _ in range(6))
        frames.append(jy901.encode_frame(types[i % len(types)], payload))
    return frames


def test_one_percent_corruption_recovers_98_percent_and_accepts_no_corrupted_frame():
    rng = random.Random(4)
    frames = _numbered_frames(5000, rng)
    data, touched = corrupt_fraction(b"".join(frames), rng, 0.01)
    hit = {i // 11 for i in touched}
    p = Jy901Parser()
    got = []
    for chunk in split_reads(data, rng, 50):
        got.extend(frames_only(p.feed(chunk, 0)))
    untouched = [i for i in range(len(frames)) if i not in hit]
    by_index = {}
    for f in got:
        raw = jy901.encode_frame(f.frame_type, f.payload)
        idx = struct.unpack("<H", f.payload[:2])[0]
        # an accepted frame must be, bit for bit, an original frame that no corruption touched
        assert idx < len(frames) and raw == frames[idx] and idx not in hit
        by_index[idx] = f
    assert len(by_index) >= 0.98 * len(untouched)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=40), max_size=8))
def test_arbitrary_chunks_never_raise_and_conserve_bytes(chunks):
    p = Jy901Parser()
    for c in chunks:
        for item in p.feed(c, 0):
            assert isinstance(item, (Jy901Frame, ParseErrorEvent))
    total = sum(len(c) for c in chunks)
    held = len(p._buf)
    assert p.stats.frames * 11 + p.stats.skipped_bytes + held == total
    assert held <= 10


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0x51, 0x52, 0x53, 0x54, 0x59]),
                          st.lists(st.integers(-32768, 32767), min_size=4, max_size=4)), min_size=1, max_size=20),
       st.integers(0, 2**32))
def test_valid_stream_split_anywhere_decodes_exactly(frames, seed):
    stream = b"".join(jy901.encode_words(t, w) for t, w in frames)
    p = Jy901Parser()
    got = [f for c in split_reads(stream, random.Random(seed), 13) for f in frames_only(p.feed(c, 0))]
    assert [(f.frame_type, list(f.words())) for f in got] == [(t, w) for t, w in frames]
