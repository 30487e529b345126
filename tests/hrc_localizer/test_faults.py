"""The fault injectors rewrite only their kind of record inside the window, deterministically."""
from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_io.records import BaroSample, ImuSample, RangeFrame, TruthSample
from hrc_localizer import faults as F
from hrc_localizer.height import pressure_to_height_m
from tests.hrc_localizer import synth as S

CELL = S.make_cell(S.PAPER_ANCHORS, offsets_m={"A": 0.2})
TRUTH = (0.5, -0.5, 1.0)


def stream():
    out = []
    for k in range(40):
        t = k * 50_000_000
        out.append(TruthSample(t, TRUTH))
        out.append(RangeFrame(t, {a.id: float(np.linalg.norm(np.subtract(a.position_m, TRUTH))) + a.range_offset_m + 0.01 * k
                                  for a in CELL.anchors}, seq=k))
        out.append(ImuSample(t, (0.0, 0.1 * k, 9.8), (0.0, 0.0, 0.01 * k), (1.0, 0.0, 0.0, 0.0), seq=k))
        out.append(BaroSample(t, "tag", 101000.0 - k))
        out.append(BaroSample(t, "base", 100990.0 + k))
    return out


def split(records, start_s=1.0, end_s=1.5):
    inside = [r for r in records if start_s * 1e9 <= r.t_ns < end_s * 1e9]
    outside = [r for r in records if not start_s * 1e9 <= r.t_ns < end_s * 1e9]
    return inside, outside


def test_records_outside_the_window_are_the_same_objects():
    original = stream()
    _, before = split(original)
    _, after = split(F.inject(original, F.RangeValue(1e9), 1.0, 1.5))
    assert all(a is b for a, b in zip(before, after))


@pytest.mark.parametrize("value", [1e9, -1.0, 0.0, 62.0])
def test_range_value(value):
    inside, _ = split(F.inject(stream(), F.RangeValue(value), 1.0, 1.5))
    frames = [r for r in inside if isinstance(r, RangeFrame)]
    assert frames and all(set(f.ranges_m.values()) == {value} for f in frames)
    assert all(f.seq is not None for f in frames)


def test_frozen_ranges_repeat_the_last_ones_before_the_window():
    original = stream()
    last = [r for r in original if isinstance(r, RangeFrame) and r.t_ns < 1e9][-1]
    inside, _ = split(F.inject(original, F.FrozenRanges(), 1.0, 1.5))
    assert all(dict(f.ranges_m) == dict(last.ranges_m) for f in inside if isinstance(f, RangeFrame))


def test_ranges_from_point_keep_the_noise():
    original = stream()
    point = np.array([0.0, 7.0, 1.0])
    inside, _ = split(F.inject(original, F.RangesFromPoint(CELL, point), 1.0, 1.5))
    orig_inside, _ = split(original)
    for f, o in zip([r for r in inside if isinstance(r, RangeFrame)], [r for r in orig_inside if isinstance(r, RangeFrame)]):
        for a in CELL.anchors:
            noise = o.ranges_m[a.id] - np.linalg.norm(np.subtract(a.position_m, TRUTH))
            assert f.ranges_m[a.id] == pytest.approx(np.linalg.norm(point - a.position_m) + noise)


def test_ranges_from_point_needs_truth():
    frames = [r for r in stream() if isinstance(r, RangeFrame)]
    with pytest.raises(ValueError, match="TruthSample"):
        F.inject(frames, F.RangesFromPoint(CELL, (0.0, 7.0, 1.0)), 0.0)


def test_swapped_anchors():
    original = stream()
    inside, _ = split(F.inject(original, F.SwappedAnchors("A", "C"), 1.0, 1.5))
    orig_inside, _ = split(original)
    for f, o in zip([r for r in inside if isinstance(r, RangeFrame)], [r for r in orig_inside if isinstance(r, RangeFrame)]):
        assert f.ranges_m["A"] == o.ranges_m["C"] and f.ranges_m["C"] == o.ranges_m["A"] and f.ranges_m["B"] == o.ranges_m["B"]


def test_imu_value_and_frozen_imu():
    inside, _ = split(F.inject(stream(), F.ImuValue((1e4, 1e4, 1e4)), 1.0, 1.5))
    imu = [r for r in inside if isinstance(r, ImuSample)]
    assert imu and all(s.acc_mps2 == (1e4, 1e4, 1e4) for s in imu)
    original = stream()
    last = [r for r in original if isinstance(r, ImuSample) and r.t_ns < 1e9][-1]
    inside, _ = split(F.inject(original, F.FrozenImu(), 1.0, 1.5))
    frozen = [r for r in inside if isinstance(r, ImuSample)]
    assert all(s.acc_mps2 == last.acc_mps2 and s.gyro_radps == last.gyro_radps for s in frozen)
    assert [s.t_ns for s in frozen] == sorted(s.t_ns for s in frozen) and frozen[0].t_ns >= 1e9


def test_baro_step_moves_only_that_barometer_by_the_height():
    original = stream()
    inside, _ = split(F.inject(original, F.BaroStep(83.0, "tag"), 1.0, 1.5))
    orig_inside, _ = split(original)
    for f, o in zip(inside, orig_inside):
        if isinstance(f, BaroSample) and f.location == "tag":
            assert pressure_to_height_m(f.pressure_pa) - pressure_to_height_m(o.pressure_pa) == pytest.approx(83.0, abs=1e-6)
        elif isinstance(f, BaroSample):
            assert f is o


def test_frozen_baro_and_nan_values():
    inside, _ = split(F.inject(stream(), F.FrozenBaro("base"), 1.0, 1.5))
    assert len({r.pressure_pa for r in inside if isinstance(r, BaroSample) and r.location == "base"}) == 1
    inside, _ = split(F.inject(stream(), F.NanValues(["imu", "baro"]), 1.0, 1.5))
    assert all(math.isnan(r.acc_mps2[0]) for r in inside if isinstance(r, ImuSample))
    assert all(math.isnan(r.pressure_pa) for r in inside if isinstance(r, BaroSample))
    assert all(not math.isnan(v) for r in inside if isinstance(r, RangeFrame) for v in r.ranges_m.values())
    with pytest.raises(ValueError, match="unknown kinds"):
        F.NanValues(["gps"])
