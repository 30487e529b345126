"""Noise-free exactness of every estimator, seeded statistical tests, and robust-ekf robustness."""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from firmware_io.records import BaroSample, ImuSample, RangeFrame
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.methods import METHODS as ALL_METHODS, make_estimator
from hrc_localizer.evaluate import Track, metrics
from hrc_localizer.frontend import FrontendParams
from hrc_localizer.height import HeightFusion, HeightParams
from hrc_localizer.pipeline import localize
from tests.hrc_localizer import synth as S

METHODS = ["sgl", "wls", "lskf", "robust-ekf"]
LAYOUTS = {"paper-coplanar": S.PAPER_ANCHORS, "mixed-heights": S.MIXED_ANCHORS}


def run(anchors, traj, config, method, cell=None):
    cell = cell or S.make_cell(anchors)
    recs = S.generate(anchors, traj, config)
    est = localize(S.sensor_records(recs), cell, make_estimator(method, cell))
    return est, S.position_errors(est, traj), recs


def test_every_method_is_registered():
    assert set(METHODS) <= set(ALL_METHODS)


# --- noise-free exactness -----------------------------------------------------------------------------------

@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("method", METHODS)
def test_noise_free_static_tag_exact(method, layout):
    anchors = LAYOUTS[layout]
    traj = S.static((0.4, -0.7, 1.1))
    est, err, _ = run(anchors, traj, S.SynthConfig(duration_s=5.0), method)
    assert len(est) == 101
    # per-epoch methods from the first tick with a height; filters after their start-up tick
    tail = err[2:]
    assert np.all(np.isfinite(tail))
    assert np.max(tail) < 1e-6
    assert all(e.status is Status.OK for e in est[2:])
    assert all(np.all(np.linalg.eigvalsh(e.cov_m2) > 0) for e in est[2:])


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("method", METHODS)
def test_noise_free_slow_trajectory(method, layout):
    """A slow horizontal circle (5 cm/s): per-epoch methods exact, filters within a few mm after start-up."""
    anchors = LAYOUTS[layout]
    traj = S.circle((0.2, 0.1, 1.0), 1.0, 120.0)
    est, err, _ = run(anchors, traj, S.SynthConfig(duration_s=20.0), method)
    settled = err[40:]  # after 2 s
    if method in ("sgl", "wls"):
        assert np.max(settled) < 1e-6
    else:
        assert np.max(settled) < 5e-3
    assert all(e.status is Status.OK for e in est[40:])


def test_robust_ekf_noise_free_vertical_motion_with_uwb_z():
    """A single barometer: robust-ekf takes z from UWB and the raw barometer heights, so it has no EMA lag
    on a moving tag (per-epoch methods lag in z)."""
    traj = S.circle((0.2, 0.1, 1.0), 1.0, 120.0, z_amp_m=0.2, z_period_s=60.0)
    cell = S.make_cell(S.MIXED_ANCHORS, base_height_m=None, start_height_m=1.0)
    cfg = S.SynthConfig(duration_s=20.0, baro="tag")
    est, err_ekf, _ = run(S.MIXED_ANCHORS, traj, cfg, "robust-ekf", cell)
    _, err_wls, _ = run(S.MIXED_ANCHORS, traj, cfg, "wls", cell)
    assert np.max(err_ekf[60:]) < 5e-3  # after 3 s: the single barometer's start reference has settled
    assert np.max(err_ekf[60:]) < np.max(err_wls[60:])


def test_robust_ekf_coplanar_anchors_take_z_from_the_height_fusion():
    """Coplanar anchors and two barometers: UWB carries no usable z, so z and its variance are the
    dual-barometer fusion's (eq. 1-4), exactly as wls uses them, while x, y come from the filter."""
    traj = S.circle((0.2, 0.1, 1.0), 1.0, 30.0, z_amp_m=0.2, z_period_s=20.0)
    cfg = S.SynthConfig(duration_s=20.0, seed=4, range_sd_m=0.05, baro_sd_pa=1.0)
    ekf, _, _ = run(S.PAPER_ANCHORS, traj, cfg, "robust-ekf")
    wls, _, _ = run(S.PAPER_ANCHORS, traj, cfg, "wls")
    pairs = [(a, b) for a, b in zip(ekf[40:], wls[40:]) if b.status is Status.OK]
    assert len(pairs) > 300
    for a, b in pairs:
        assert a.p_m[2] == pytest.approx(b.p_m[2], abs=1e-9)
        assert a.cov_m2[2, 2] == pytest.approx(b.cov_m2[2, 2], rel=1e-9)
        assert np.all(a.cov_m2[:2, 2] == 0.0)


@pytest.mark.parametrize("method", METHODS)
def test_noise_free_round_robin_static(method):
    traj = S.static((-0.6, 0.9, 0.8))
    est, err, _ = run(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=5.0, round_robin=True, range_rate_hz=40.0), method)
    assert np.max(err[10:]) < 1e-6


@pytest.mark.parametrize("method", METHODS)
def test_offsets_from_cell_are_subtracted(method):
    offsets = {"A": -0.25, "B": 0.18, "C": -0.31, "D": 0.12}
    traj = S.static((0.4, -0.7, 1.1))
    cell = S.make_cell(S.PAPER_ANCHORS, offsets_m=offsets)
    _, err, _ = run(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=3.0, offsets_m=offsets), method, cell)
    assert np.max(err[2:]) < 1e-6
    _, err_uncal, _ = run(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=3.0, offsets_m=offsets), method)
    assert np.median(err_uncal[2:]) > 0.02


# --- seeded statistics ---------------------------------------------------------------------------------------

def test_wls_covariance_consistent_nees():
    """Gaussian ranges with the cell's sd (0.1 m), exact height: mean NEES of the (x, y) fix ~ 2."""
    nees = []
    for k, p in enumerate([(0.3, -0.7, 1.1), (-1.2, 1.0, 0.6), (1.5, 1.6, 1.4)]):
        traj = S.static(p)
        est, _, _ = run(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=40.0, seed=10 + k, range_sd_m=0.1), "wls")
        for e in est[2:]:
            d = (e.p_m - np.asarray(p))[:2]
            nees.append(float(d @ np.linalg.solve(e.cov_m2[:2, :2], d)))
    nees = np.array(nees)
    assert len(nees) > 2000
    assert 1.8 < nees.mean() < 2.2
    assert 0.93 < np.mean(nees <= 5.991) < 0.97  # chi-square 2 dof, 95 %


@pytest.mark.parametrize("seed", [1, 2])
def test_robust_ekf_beats_wls_with_nlos_and_outliers(seed):
    traj = S.Harmonic((0.0, 0.0, 1.0), (1.5, 1.2, 0.3), (23.0, 31.0, 17.0), (0.3, 1.1, 0.0))
    cfg = S.SynthConfig(duration_s=60.0, seed=seed, range_sd_m=0.07, range_corr_sd_m=0.05, nlos_prob=0.1,
                        nlos_mean_m=0.4, outlier_prob=0.01, baro_sd_pa=1.0)
    # a calibrated cell: LOS range sd of white + slow errors; the synthetic barometers have no offset
    # between them, so the front end is told so
    cell = S.make_cell(S.PAPER_ANCHORS, offset_sd_m=0.02, range_sd_m=float(np.hypot(0.07, 0.05)))
    frontend = FrontendParams(height=HeightParams(dual_offset_sd_m=0.0))
    recs = S.generate(S.PAPER_ANCHORS, traj, cfg)
    truth = S.truth_arrays(recs)
    m = {}
    for method in ("wls", "robust-ekf"):
        est = localize(S.sensor_records(recs), cell, make_estimator(method, cell), frontend_params=frontend)
        m[method] = metrics(Track.from_estimates(est), *truth)
    assert m["robust-ekf"]["rmse_3d_m"] < 0.5 * m["wls"]["rmse_3d_m"]
    assert m["robust-ekf"]["p95_m"] < m["wls"]["p95_m"]
    assert 0.85 <= m["robust-ekf"]["coverage_95"] <= 0.99


def _height_run(config, base_height_m, start_height_m, use_base=True, z=1.0, params=HeightParams()):
    recs = S.generate(S.PAPER_ANCHORS, S.static((0.0, 0.0, z)), config)
    return _fused_heights(recs, HeightFusion(base_height_m, start_height_m, params, use_base=use_base))


def _fused_heights(recs, fusion):
    """[(t_s, z_m, var_m2, mode)] of the fused height after every tag barometer sample."""
    out = []
    for r in recs:
        if isinstance(r, ImuSample):
            fusion.on_imu(r)
        elif isinstance(r, BaroSample):
            fusion.on_baro(r)
            if r.location == "tag":
                h = fusion.estimate(r.t_ns)
                if h is not None:
                    out.append((r.t_ns * 1e-9, h.z_m, h.var_m2, h.mode))
    return out


@functools.lru_cache(maxsize=None)
def _static_height_ratio(imu):
    """actual / reported variance of the fused height, static tag, 1.2 Pa barometer noise (~0.1 m). The
    synthetic barometers have no offset between them, so the offset term is left out here."""
    cfg = S.SynthConfig(duration_s=240.0, seed=7, baro_sd_pa=1.2, imu_rate_hz=imu, truth_rate_hz=None)
    out = _height_run(cfg, S.PAPER_BASE_HEIGHT_M, None, params=HeightParams(dual_offset_sd_m=0.0))
    t, z, var, mode = zip(*out)
    t, z, var = np.array(t), np.array(z), np.array(var)
    keep = t > 40.0  # the online noise-variance estimate has converged
    assert set(mode) == {"dual"}
    assert abs(np.mean(z[keep]) - 1.0) < 0.03
    return float(np.mean((z[keep] - 1.0) ** 2) / np.mean(var[keep]))


@pytest.mark.parametrize("imu", [100.0, None], ids=["imu", "no-imu"])
def test_height_variance_never_overconfident_static_tag(imu):
    assert _static_height_ratio(imu) < 1.5


@pytest.mark.parametrize("imu", [100.0, None], ids=["imu", "no-imu"])
def test_height_variance_consistent_static_tag(imu):
    assert 0.6 < _static_height_ratio(imu) < 1.5


def test_dual_height_variance_carries_the_offset_between_the_barometers():
    """Two barometers zeroed side by side still differ by a few cm: the dual height's variance never drops
    below that offset's, so a pair 5 cm apart is inside the 95 % band."""
    cfg = S.SynthConfig(duration_s=30.0, seed=7, baro_sd_pa=0.3, truth_rate_hz=None)
    out = _height_run(cfg, S.PAPER_BASE_HEIGHT_M + 0.05, None)  # the base barometer 5 cm above where the cell says
    late = [(z, var) for t, z, var, _ in out if t > 5.0]
    offset = HeightParams().dual_offset_sd_m
    assert all(var >= offset ** 2 for _, var in late)
    assert np.mean([(z - 1.0) ** 2 <= 3.84 * var for z, var in late]) > 0.95


def test_height_variance_counts_the_ema_lag_of_slow_vertical_motion():
    """A tag rising at 0.1 m/s (below the 0.15 m/s fast-weight threshold) lags the slow EMA by ~0.1 m; the
    variance, measured from the EMA's own residuals, covers it (the v_z estimate reads low without an
    attitude quaternion)."""
    traj = S.Harmonic((0.0, 0.0, 1.0), (0.0, 0.0, 0.3), (1.0, 1.0, 17.0))
    recs = S.generate(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=60.0, seed=1, baro_sd_pa=1.0))
    out = _fused_heights(recs, HeightFusion(S.PAPER_BASE_HEIGHT_M, None, HeightParams(dual_offset_sd_m=0.0)))
    inside = [(z - traj.position(t)[2]) ** 2 <= 3.84 * var for t, z, var, _ in out if t > 10.0]
    assert np.mean(inside) > 0.85


def test_dual_barometer_cancels_common_drift_single_does_not():
    """Reference pressure falls 60 Pa over a minute (about 5 m of apparent height): dual mode is unaffected."""
    cfg = S.SynthConfig(duration_s=60.0, seed=3, baro_sd_pa=0.3, drift_pa=lambda t: -1.0 * t, truth_rate_hz=None)
    dual = np.array([(t, z) for t, z, _, _ in _height_run(cfg, S.PAPER_BASE_HEIGHT_M, None)])
    single = np.array([(t, z) for t, z, _, _ in _height_run(cfg, S.PAPER_BASE_HEIGHT_M, 1.0, use_base=False)])
    late = dual[:, 0] > 5.0
    assert np.max(np.abs(dual[late, 1] - 1.0)) < 0.05
    assert abs(single[-1, 1] - 1.0) > 3.0


@pytest.mark.parametrize("start", [0.8, 1.3])
def test_single_barometer_mode_uses_start_height(start):
    """Single-barometer mode: the height is referenced to start_height_m during the first second."""
    cfg = S.SynthConfig(duration_s=10.0, seed=4, baro="tag", baro_sd_pa=0.3, truth_rate_hz=None)
    out = _height_run(cfg, None, start, z=1.1)
    t, z, var, mode = map(np.array, zip(*out))
    assert set(mode) == {"single"}
    assert abs(np.mean(z[t > 3.0]) - start) < 0.03
    # the variance carries the unmodelled single-barometer drift (0.002 m/s) since the reference
    assert var[-1] >= (0.002 * (t[-1] - t[0])) ** 2


def test_single_barometer_follows_height_change_after_start():
    traj = S.Harmonic((0.0, 0.0, 1.0), (0.0, 0.0, 0.4), (1.0, 1.0, 40.0))  # z starts at 1.0, peaks at 1.4 at 10 s
    cell = S.make_cell(S.PAPER_ANCHORS, base_height_m=None, start_height_m=1.0)
    recs = S.generate(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=12.0, baro="tag"))
    est = localize(S.sensor_records(recs), cell, make_estimator("wls", cell))
    e10 = next(e for e in est if e.t_ns >= 10_000_000_000)
    assert e10.p_m[2] == pytest.approx(1.4, abs=0.06)  # EMA lag on a 0.06 m/s change


# --- robust-ekf robustness -------------------------------------------------------------------------------------

TRAJ = S.circle((0.2, 0.1, 1.0), 1.0, 30.0)
NOISY = dict(seed=3, range_sd_m=0.05, baro_sd_pa=1.0)


def _ekf(anchors, traj, cell=None, **cfg):
    cell = cell or S.make_cell(anchors, base_height_m=S.PAPER_BASE_HEIGHT_M, offset_sd_m=0.02)
    kw = {"duration_s": 20.0, **NOISY, **cfg}
    est, err, _ = run(anchors, traj, S.SynthConfig(**kw), "robust-ekf", cell)
    return est, err


def _at(est, t_s):
    return next(e for e in est if e.t_ns >= int(round(t_s * 1e9)))


def test_robust_ekf_three_anchors():
    anchors = {k: S.PAPER_ANCHORS[k] for k in "ABC"}
    est, err = _ekf(anchors, TRAJ)
    assert est[0].status is Status.LOST or est[0].status is Status.DEGRADED
    assert np.sqrt(np.mean(err[40:] ** 2)) < 0.1
    assert all(e.status is Status.OK for e in est[40:])


def test_robust_ekf_anchors_dropping_in_and_out():
    est, err = _ekf(S.PAPER_ANCHORS, TRAJ, outages={"A": [(8.0, 12.0)], "B": [(8.0, 12.0)], "C": [(14.0, 15.0)]},
                    dropout_prob=0.1)
    assert all(np.all(np.isfinite(e.p_m)) and np.all(np.isfinite(e.cov_m2)) for e in est[1:])
    before, during, after = _at(est, 7.5), _at(est, 11.5), _at(est, 19.0)
    assert before.status is Status.OK and after.status is Status.OK
    assert during.status is Status.DEGRADED and "anchors" in during.reason
    assert np.trace(during.cov_m2[:2, :2]) > 1.5 * np.trace(before.cov_m2[:2, :2])
    # one anchor of four missing is not a degradation
    assert _at(est, 14.8).status is Status.OK
    assert np.sqrt(np.mean(err[40:] ** 2)) < 0.12


def test_robust_ekf_all_ranges_stop_lost_with_growing_covariance():
    est, _ = _ekf(S.PAPER_ANCHORS, TRAJ, ranges_until_s=10.0)
    assert _at(est, 9.9).status is Status.OK
    late = [e for e in est if e.t_ns >= 12_000_000_000]
    assert all(e.status is Status.LOST for e in late)
    assert "no range" in late[0].reason
    traces = [np.trace(e.cov_m2[:2, :2]) for e in est if e.t_ns >= 10_000_000_000]
    assert np.all(np.diff(traces) > 0)
    assert traces[-1] > 100 * traces[0]


def test_robust_ekf_large_jump_resets_and_reconverges():
    est, err = _ekf(S.PAPER_ANCHORS, S.Jump(TRAJ, 10.0, (2.0, 1.0, 0.0)))
    window = [e for e in est if 10e9 <= e.t_ns < 13e9]
    assert any("reset" in e.reason and e.status is Status.DEGRADED for e in window)
    t = np.array([e.t_ns for e in est]) * 1e-9
    assert np.max(err[t >= 13.0]) < 0.2
    assert all(e.status is Status.OK for e in est if e.t_ns >= 14e9)


def test_robust_ekf_moderate_jump_is_not_reported_ok():
    est, err = _ekf(S.PAPER_ANCHORS, S.Jump(TRAJ, 10.0, (1.0, -0.8, 0.0)))
    t = np.array([e.t_ns for e in est]) * 1e-9
    bad_ok = [(tt, x) for tt, x, e in zip(t, err, est) if tt >= 10.5 and x > 0.5 and e.status is Status.OK]
    assert not bad_ok, f"ok with a large error at {bad_ok[:3]}"


def test_robust_ekf_degraded_after_reset_says_why():
    est, _ = _ekf(S.PAPER_ANCHORS, S.Jump(TRAJ, 10.0, (2.0, 1.0, 0.0)))
    if not any("reset" in e.reason for e in est):
        pytest.skip("no reset in this run (see test_robust_ekf_large_jump_resets_and_reconverges)")
    silent = [e.t_ns * 1e-9 for e in est if e.status is not Status.OK and not e.reason]
    assert not silent, f"not ok without a reason at t = {silent[:3]} s"


@pytest.mark.parametrize("method", ["robust-ekf", "wls"])
def test_coplanar_without_barometer_is_degraded_with_reason(method):
    cell = S.make_cell(S.PAPER_ANCHORS, base_height_m=None)
    est, err, _ = run(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=5.0, baro=None, seed=3, range_sd_m=0.05),
                      method, cell)
    late = est[40:]
    assert all(e.status is Status.DEGRADED for e in late)
    assert all("coplanar" in e.reason for e in late)
    assert all(np.all(np.isfinite(e.p_m)) for e in late)


def test_coplanar_without_barometer_never_claims_ok():
    """No 'ok' status, a reason, and a z variance that covers the mirror image of the fix in the anchor
    plane (coplanar ranges cannot tell above from below)."""
    cell = S.make_cell(S.PAPER_ANCHORS, base_height_m=None)
    for method in ("robust-ekf", "wls"):
        est, _, _ = run(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=3.0, baro=None, seed=3, range_sd_m=0.05),
                        method, cell)
        for e in est:
            assert e.status is not Status.OK
            assert e.reason
            if np.all(np.isfinite(e.p_m)):
                assert e.cov_m2[2, 2] >= 0.99 * (e.p_m[2] - S.PAPER_BASE_HEIGHT_M) ** 2


def test_non_coplanar_without_barometer_gives_3d_fix():
    cell = S.make_cell(S.MIXED_ANCHORS, base_height_m=None)
    est, err, _ = run(S.MIXED_ANCHORS, TRAJ, S.SynthConfig(duration_s=10.0, baro=None, seed=3, range_sd_m=0.05),
                      "robust-ekf", cell)
    assert np.sqrt(np.mean(err[40:] ** 2)) < 0.15
    assert sum(e.status is Status.OK for e in est[40:]) > 0.9 * len(est[40:])


def test_impossible_ranges_rejected_by_frontend():
    traj = S.static((0.4, -0.7, 1.1))
    recs = S.generate(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=3.0))
    bad = [RangeFrame(r.t_ns, {"A": -12.6, "B": 254.0}) for r in recs if isinstance(r, RangeFrame)][::4]
    merged = sorted(S.sensor_records(recs) + bad, key=lambda r: r.t_ns)
    cell = S.make_cell(S.PAPER_ANCHORS)
    for method in METHODS:
        est = localize(merged, cell, make_estimator(method, cell))
        assert np.max(S.position_errors(est[2:], traj)) < 1e-6


class _BiasedLearned:
    """A stand-in for a learned model outside its training distribution: confidently 0.6 m off in x."""

    method = "biased"

    def __init__(self, traj) -> None:
        self.traj = traj

    def step(self, inputs):
        p = self.traj.position(inputs.t_ns * 1e-9) + np.array([0.6, 0.0, 0.0])
        return Estimate(inputs.t_ns, p, np.eye(3) * 0.05 ** 2, Status.OK, self.method)


def test_learned_fusion_guard_keeps_a_biased_model_out():
    """A confidently biased learned output must not drag the filter: the guarded fusion stays as good as
    the filter alone, while the same fusion without the gate is pulled away."""
    from hrc_localizer.estimators.fused import EkfWithLearned, GuardParams, LearnedGuard
    cell = S.make_cell(S.PAPER_ANCHORS, base_height_m=S.PAPER_BASE_HEIGHT_M)
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=20.0, seed=12, range_sd_m=0.05, baro_sd_pa=1.0))
    truth = S.truth_arrays(recs)

    def rmse(est):
        return metrics(Track.from_estimates(localize(S.sensor_records(recs), cell, est)), *truth)["rmse_3d_m"]

    alone = rmse(make_estimator("robust-ekf", cell))
    guarded = rmse(EkfWithLearned(make_estimator("robust-ekf", cell), _BiasedLearned(TRAJ)))
    never_refuses = GuardParams(gate_chi2=math.inf, gate_chi2_healthy=math.inf, disagree_mean_chi2=math.inf,
                                reentry_mean_chi2=math.inf)
    unguarded = rmse(EkfWithLearned(make_estimator("robust-ekf", cell), _BiasedLearned(TRAJ),
                                    LearnedGuard(None, None, (), 1.0, never_refuses)))
    assert guarded < 1.2 * alone
    assert unguarded > 2.0 * alone  # the guard is what keeps it out


def test_recommended_survives_an_out_of_distribution_learned_model():
    """The shipped Geo-LSTM was trained on the drill tasks and arm trajectories; on a circle through the
    middle of the cell its output is 0.37 m off (stuck near one point). Fed back into the filter state it
    dragged the filter to 0.34 m. Fused at the output, the filter inside stays exactly what it is alone,
    and the gate bounds what the network can do to the output."""
    from hrc_localizer.methods import recommended_estimator
    cell = S.make_cell(S.PAPER_ANCHORS, base_height_m=S.PAPER_BASE_HEIGHT_M)
    rec, choice = recommended_estimator(cell)
    if "geo-lstm" not in choice:
        pytest.skip(f"no shipped Geo-LSTM for the paper cell ({choice})")
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=10.0, seed=12, range_sd_m=0.05, baro_sd_pa=1.0))
    truth = S.truth_arrays(recs)
    inner = []
    step = rec.ekf.step
    rec.ekf.step = lambda inputs: inner.append(step(inputs)) or inner[-1]
    fused = metrics(Track.from_estimates(localize(S.sensor_records(recs), cell, rec)), *truth)
    alone = localize(S.sensor_records(recs), cell, make_estimator("robust-ekf", cell))
    assert all(np.array_equal(a.p_m, b.p_m, equal_nan=True) for a, b in zip(inner, alone))
    assert fused["rmse_3d_m"] < 0.15


@pytest.mark.parametrize("z_m", [0.08, 1.2])
def test_two_barometers_give_z_even_between_anchors_at_several_heights(z_m):
    """Two barometers, anchors at several heights, range errors that are mostly slow (as on both real
    logs): z is the height fusion's, on the floor below the anchors and between them alike, and the filter
    is within 10 % of wls (slow range errors cannot be averaged away) and honestly covered."""
    traj = S.circle((0.2, 0.1, z_m), 1.0, 30.0, z_amp_m=0.05, z_period_s=20.0)
    cfg = S.SynthConfig(duration_s=60.0, seed=3, range_sd_m=0.05, range_corr_sd_m=0.08, range_corr_tau_s=5.0,
                        baro_sd_pa=1.0, round_robin=True, range_rate_hz=24.0, imu_acc_sd_mps2=0.02)
    cell = S.make_cell(S.MIXED_ANCHORS, offset_sd_m=0.02, range_sd_m=float(np.hypot(0.05, 0.08)))
    recs = S.generate(S.MIXED_ANCHORS, traj, cfg)
    truth = S.truth_arrays(recs)
    ekf = make_estimator("robust-ekf", cell)
    m = {name: metrics(Track.from_estimates(localize(S.sensor_records(recs), cell, est)), *truth)
         for name, est in (("wls", make_estimator("wls", cell)), ("ekf", ekf))}
    assert not ekf.z_from_uwb
    assert m["ekf"]["rmse_z_m"] == pytest.approx(m["wls"]["rmse_z_m"], rel=1e-6)
    assert m["ekf"]["rmse_3d_m"] <= 1.10 * m["wls"]["rmse_3d_m"]
    assert 0.90 <= m["ekf"]["coverage_95"]


def test_robust_ekf_health_reports_an_anchor_behind_an_obstacle():
    """`healthy()` is true on clean LOS data and false while an anchor's ranges are persistently long."""
    from hrc_localizer.pipeline import ticks
    from hrc_localizer.frontend import Frontend
    cell = S.make_cell(S.PAPER_ANCHORS, base_height_m=S.PAPER_BASE_HEIGHT_M, offset_sd_m=0.02, range_sd_m=0.05)
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=20.0, **NOISY))
    recs = [r if not (isinstance(r, RangeFrame) and 10e9 <= r.t_ns < 15e9 and "A" in r.ranges_m)
            else RangeFrame(r.t_ns, {**r.ranges_m, "A": r.ranges_m["A"] + 0.3}) for r in recs]
    ekf = make_estimator("robust-ekf", cell)
    health = {}
    for inputs in ticks(S.sensor_records(recs), Frontend(cell)):
        ekf.step(inputs)
        health[inputs.t_ns] = ekf.healthy(inputs.t_ns)
    t = np.array(sorted(health)) * 1e-9
    h = np.array([health[k] for k in sorted(health)])
    assert h[(t > 4.0) & (t < 10.0)].mean() > 0.9
    assert h[(t > 12.0) & (t < 15.0)].mean() < 0.2


def test_gauss_newton_without_covariance_finds_the_same_fix():
    from hrc_localizer.estimators.wls import gauss_newton
    anchors = np.array([[-2.5, -2.5, 1.9], [2.5, -2.5, 1.9], [2.5, 2.5, 1.9], [-2.5, 2.5, 1.9]])
    truth = np.array([0.4, -0.3, 1.2])
    ranges = np.linalg.norm(anchors - truth, axis=1) + np.array([0.03, -0.02, 0.25, 0.01])
    sd = np.full(4, 0.05)
    full = gauss_newton(anchors, ranges, sd, truth + 0.2, 1.2)
    bare = gauss_newton(anchors, ranges, sd, truth + 0.2, 1.2, covariance=False)
    assert np.array_equal(bare.p_m, full.p_m) and np.array_equal(bare.residuals_m, full.residuals_m)
    assert bare.converged == full.converged
    assert bare.cov_m2 is None and np.isnan(bare.condition)
    assert full.cov_m2.shape == (3, 3) and full.condition >= 1.0
