"""The test-data generator itself: noise-free data are exactly consistent; options do what they say."""
from __future__ import annotations

import numpy as np
import pytest

from firmware_io.records import BaroSample, ImuSample, RangeFrame, TruthSample
from hrc_localizer.height import G_MPS2, pressure_to_height_m
from tests.hrc_localizer import synth as S

TRAJ = S.circle((0.2, 0.1, 1.0), 1.0, 12.0, z_amp_m=0.3, z_period_s=7.0)


def test_noise_free_records_are_exactly_consistent():
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=3.0, attitude_wxyz=(0.9, 0.1, -0.3, 0.2),
                                                             imu_quat=True))
    assert [r.t_ns for r in recs] == sorted(r.t_ns for r in recs)
    kinds = {type(r) for r in recs}
    assert kinds == {RangeFrame, BaroSample, ImuSample, TruthSample}
    for r in recs:
        t = r.t_ns * 1e-9
        p = TRAJ.position(t)
        if isinstance(r, RangeFrame):
            assert set(r.ranges_m) == set(S.PAPER_ANCHORS)
            for a, d in r.ranges_m.items():
                assert d == pytest.approx(np.linalg.norm(p - np.array(S.PAPER_ANCHORS[a])), abs=1e-12)
        elif isinstance(r, BaroSample):
            z = p[2] if r.location == "tag" else S.PAPER_BASE_HEIGHT_M
            assert pressure_to_height_m(r.pressure_pa) == pytest.approx(z, abs=1e-8)
        elif isinstance(r, ImuSample):
            R = S.quat_to_matrix(r.quat_wxyz)
            world = R @ np.array(r.acc_mps2) - np.array([0, 0, G_MPS2])
            assert np.allclose(world, TRAJ.acceleration(t), atol=1e-9)
        else:
            assert np.allclose(r.p_m, p, atol=1e-12)


@pytest.mark.parametrize("traj, times", [
    (TRAJ, (0.3, 2.0, 5.7)),
    (S.StillThen((0.5, -0.2, 0.1), 4.0, TRAJ, blend_s=2.0), (1.0, 4.3, 5.0, 5.9, 7.0)),  # still, blending, after
])
def test_derivatives_match_finite_differences(traj, times):
    h = 1e-5
    for t in times:
        v = (traj.position(t + h) - traj.position(t - h)) / (2 * h)
        a = (traj.velocity(t + h) - traj.velocity(t - h)) / (2 * h)
        assert np.allclose(v, traj.velocity(t), atol=1e-6)
        assert np.allclose(a, traj.acceleration(t), atol=1e-5)


def test_seeded_and_reproducible():
    cfg = S.SynthConfig(duration_s=2.0, seed=5, range_sd_m=0.1, nlos_prob=0.2, baro_sd_pa=1.0)
    a, b = S.generate(S.PAPER_ANCHORS, TRAJ, cfg), S.generate(S.PAPER_ANCHORS, TRAJ, cfg)
    ranges = lambda rs: [dict(r.ranges_m) for r in rs if isinstance(r, RangeFrame)]  # noqa: E731
    assert ranges(a) == ranges(b)
    cfg.seed = 6
    assert ranges(S.generate(S.PAPER_ANCHORS, TRAJ, cfg)) != ranges(a)


def test_round_robin_nlos_outliers_dropouts():
    cfg = S.SynthConfig(duration_s=50.0, seed=1, round_robin=True, nlos_prob=0.2, nlos_mean_m=0.5,
                        outlier_prob=0.02, dropout_prob=0.1, baro=None, imu_rate_hz=None, truth_rate_hz=None)
    frames = S.generate(S.PAPER_ANCHORS, S.static((0.3, 0.2, 1.0)), cfg)
    assert all(len(f.ranges_m) == 1 for f in frames)
    assert 0.85 * 1001 < len(frames) < 0.95 * 1001
    err = np.array([d - np.linalg.norm(np.array([0.3, 0.2, 1.0]) - np.array(S.PAPER_ANCHORS[a]))
                    for f in frames for a, d in f.ranges_m.items()])
    assert np.mean(err < -1e-9) < 0.03                      # NLOS biases are positive; only outliers go short
    assert 0.15 < np.mean(err > 1e-9) < 0.25
    assert 0.3 < np.mean(err[(err > 0) & (err < 5)]) < 0.7


def test_common_drift_and_outages():
    cfg = S.SynthConfig(duration_s=10.0, drift_pa=lambda t: 5.0 * t, outages={"B": [(2.0, 4.0)]}, ranges_until_s=8.0)
    recs = S.generate(S.PAPER_ANCHORS, S.static((0, 0, 1.0)), cfg)
    frames = [r for r in recs if isinstance(r, RangeFrame)]
    assert max(f.t_ns for f in frames) < 8e9
    assert all("B" not in f.ranges_m for f in frames if 2e9 <= f.t_ns < 4e9)
    assert all("B" in f.ranges_m for f in frames if f.t_ns >= 4e9)
    tag = [r for r in recs if isinstance(r, BaroSample) and r.location == "tag"]
    base = [r for r in recs if isinstance(r, BaroSample) and r.location == "base"]
    diff = [pressure_to_height_m(t.pressure_pa) - pressure_to_height_m(b.pressure_pa) for t, b in zip(tag, base)]
    assert np.allclose(diff, 1.0 - S.PAPER_BASE_HEIGHT_M, atol=2e-3)   # the difference cancels the drift
    assert pressure_to_height_m(tag[0].pressure_pa) - pressure_to_height_m(tag[-1].pressure_pa) > 3.0  # 50 Pa ~ 4 m
