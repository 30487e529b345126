"""The recommended estimator (estimators/fused.py): the snapshot supervisor, the learned-model guard and
what `recommended_estimator` says it chose."""
from __future__ import annotations

import numpy as np
import pytest

from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.fused import EkfWithLearned, FusionParams, GuardParams, LearnedGuard, SnapshotSupervisor
from hrc_localizer.estimators.robust_ekf import RobustEkf
from hrc_localizer.evaluate import Track, metrics
from hrc_localizer.methods import recommended_estimator
from hrc_localizer.pipeline import localize
from tests.hrc_localizer import synth as S

TRAJ = S.circle((0.2, 0.1, 1.0), 1.0, 30.0)
CFG = S.SynthConfig(duration_s=30.0, seed=5, range_sd_m=0.05, baro_sd_pa=1.0)


def _cell():
    return S.make_cell(S.PAPER_ANCHORS, base_height_m=S.PAPER_BASE_HEIGHT_M, offset_sd_m=0.02)


def _run(estimator, cell, recs):
    return localize(S.sensor_records(recs), cell, estimator)


class _DriftingEkf(RobustEkf):
    """A filter with a fault: after 5 s its horizontal state walks away at 0.4 m/s and its covariance says
    it is certain to a millimetre, so the ranges do not pull it back in time (a reset re-starts it, and the
    fault goes on). (A fault several times faster outruns the supervisor's 2 s window as well.)"""

    def step(self, inputs):
        if self.initialised and inputs.t_ns > 5e9:
            self.x[0] += 0.4 * 0.05
            self.P[:2, :] = 0.0
            self.P[:, :2] = 0.0
            self.P[0, 0] = self.P[1, 1] = 1e-6
        return super().step(inputs)


def _alone_and_supervised(filter_cls):
    """(the filter's estimates alone, the supervised estimates, the supervisor) on the noisy circle."""
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    sup = SnapshotSupervisor(filter_cls(cell))
    return _run(filter_cls(cell), cell, recs), _run(sup, cell, recs), sup


def test_supervisor_leaves_a_healthy_filter_exactly_alone():
    alone, supervised, sup = _alone_and_supervised(RobustEkf)
    assert sup.reanchors == 0
    assert all(np.array_equal(a.p_m, b.p_m, equal_nan=True) and np.array_equal(a.cov_m2, b.cov_m2)
               for a, b in zip(alone, supervised))


def test_supervisor_reanchors_a_drifting_filter_and_says_so():
    faulty, supervised, sup = _alone_and_supervised(_DriftingEkf)
    err_faulty = S.position_errors(faulty, TRAJ)
    err_sup = S.position_errors(supervised, TRAJ)
    late = slice(200, None)  # after 10 s
    assert np.nanmax(err_faulty[late]) > 1.0           # the fault alone runs away ...
    assert np.nanmax(err_sup[late]) < 0.6              # ... the supervisor keeps it near the snapshot fixes
    assert sup.reanchors >= 2
    flagged = [e for e in supervised if "re-anchored on the snapshot fix" in e.reason]
    assert flagged and all(e.status is Status.DEGRADED for e in flagged)
    # the covariance of a re-anchored estimate admits the disagreement it found
    for e in flagged:
        truth = TRAJ.position(e.t_ns * 1e-9)
        d = (e.p_m - truth)[:2]
        assert d @ np.linalg.solve(e.cov_m2[:2, :2], d) < 13.8


class _Learned:
    """A stand-in learned estimator: truth plus a fixed offset, with a stated covariance."""

    method = "stand-in"

    def __init__(self, offset_m=(0.0, 0.0, 0.0), sd_m=0.03):
        self.offset = np.asarray(offset_m, float)
        self.sd = sd_m

    def step(self, inputs):
        p = TRAJ.position(inputs.t_ns * 1e-9) + self.offset
        return Estimate(inputs.t_ns, p, np.eye(3) * self.sd ** 2, Status.OK, self.method)


def _support_around(traj, t_s, voxel=0.25, origin=(-3.5, -2.5, 0.0), count=50):
    counts = {}
    for t in t_s:
        idx = np.floor((traj.position(t) - np.asarray(origin)) / voxel).astype(int)
        counts[f"{idx[0]},{idx[1]},{idx[2]}"] = count
    return {"voxel_m": voxel, "origin_m": list(origin), "counts": counts}


def test_guard_uses_a_network_in_its_element_and_the_fusion_is_no_worse_than_the_network():
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    truth = S.truth_arrays(recs)
    support = _support_around(TRAJ, np.arange(0.0, 30.0, 0.1))
    good = _Learned(sd_m=0.03)
    fused = EkfWithLearned(RobustEkf(cell), good, LearnedGuard(support, None, (), 1.0))
    m_fused = metrics(Track.from_estimates(_run(fused, cell, recs)), *truth)
    m_alone = metrics(Track.from_estimates(_run(RobustEkf(cell), cell, recs)), *truth)
    assert fused.fallback_ticks < 20   # warm-up of the filter only
    assert m_fused["rmse_3d_m"] < m_alone["rmse_3d_m"]


def test_a_fused_estimate_admits_the_shift_the_network_caused():
    """Covariance intersection plus d d^T (d: the fused point minus the filter's): a network 5 mm sure of
    itself that pulls the estimate 5 cm off the filter must not leave a covariance that excludes the
    filter's own position (along d the variance is at least |d|^2)."""
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    support = _support_around(TRAJ, np.arange(0.0, 30.0, 0.1))
    network = _Learned(offset_m=(0.05, 0.0, 0.0), sd_m=0.005)
    fused = EkfWithLearned(RobustEkf(cell), network,
                           LearnedGuard(support, None, (), 1.0, GuardParams(gate_chi2=1e9, gate_chi2_healthy=1e9)))
    alone = _run(RobustEkf(cell), cell, recs)
    out = _run(fused, cell, recs)
    used = [(a, b) for a, b in zip(alone, out) if " not used: " not in b.reason and b.t_ns > 5e9]
    assert len(used) > 100
    for a, b in used:
        d = b.p_m - a.p_m
        assert np.linalg.norm(d) > 1e-3  # the network did move it
        assert d @ np.linalg.solve(b.cov_m2, d) <= 1.0 + 1e-9
        assert np.linalg.eigvalsh(b.cov_m2 - np.outer(d, d)).min() > -1e-12


def test_the_protection_covariance_covers_the_filter_about_the_fused_point_and_changes_nothing_else():
    """`FusionParams.protection_covariance`, where the network is fused: the same estimates and covariances
    as without it, plus a protection covariance (what Z_d is sized from) whose largest axis is at least that
    of the filter's own covariance about the fused point; without the option there is none. A network 5 mm
    sure of itself is where this matters: the intersection then reports about the network's spread."""
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    support = _support_around(TRAJ, np.arange(0.0, 30.0, 0.1))

    def fused(protect):
        return EkfWithLearned(RobustEkf(cell), _Learned(offset_m=(0.05, 0.0, 0.0), sd_m=0.005),
                              LearnedGuard(support, None, (), 1.0, GuardParams(gate_chi2=1e9, gate_chi2_healthy=1e9)),
                              params=FusionParams(protection_covariance=protect))

    alone = _run(RobustEkf(cell), cell, recs)
    plain, protected = _run(fused(False), cell, recs), _run(fused(True), cell, recs)
    assert all(e.protection_cov_m2 is None for e in plain)
    bounded = 0
    for a, b, c in zip(alone, plain, protected):
        assert np.array_equal(b.p_m, c.p_m, equal_nan=True) and np.array_equal(b.cov_m2, c.cov_m2)
        if " not used: " in c.reason or c.status is Status.LOST:
            continue
        d = c.p_m - a.p_m
        lam_bound = np.linalg.eigvalsh(c.bound_cov_m2)[-1]
        assert lam_bound >= np.linalg.eigvalsh(a.cov_m2 + np.outer(d, d))[-1] - 1e-15
        assert lam_bound >= np.linalg.eigvalsh(c.cov_m2)[-1]
        bounded += c.protection_cov_m2 is not None
    assert bounded > 100


def test_the_protection_covariance_of_a_refused_network_covers_its_position_too():
    """Where the guard refuses the network (here 0.5 m off, where it never trained), the estimate is the
    filter's alone, and with `FusionParams.protection_covariance` its protection covariance admits the
    refused position: P_f + d d^T, d the disagreement (a second opinion refused is still doubt)."""
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    support = _support_around(TRAJ, np.arange(0.0, 10.0, 0.1))
    network = _Learned(offset_m=(0.5, 0.0, 0.0))
    fused = EkfWithLearned(RobustEkf(cell), network, LearnedGuard(support, None, (), 1.0),
                           params=FusionParams(protection_covariance=True))
    refused = [e for e in _run(fused, cell, recs) if " not used: " in e.reason and e.status is not Status.LOST]
    assert len(refused) > 100
    for e in refused:
        d = TRAJ.position(e.t_ns * 1e-9) + network.offset - e.p_m  # the refused network's position - the filter's
        assert np.linalg.norm(d) > 0.3
        assert d @ np.linalg.solve(e.protection_cov_m2, d) <= 1.0 + 1e-9
        assert np.linalg.eigvalsh(e.protection_cov_m2 - e.cov_m2).min() > -1e-12


def test_the_uncertainty_calibration_and_the_integrity_monitor_carry_the_protection_covariance():
    from hrc_localizer.integrity import CheckResult, IntegrityParams, IntegrityReport, worsened
    from hrc_localizer.uncertainty import UncertaintyCalibration
    honest, bound = np.eye(3) * 0.01, np.diag([0.04, 0.02, 0.01])
    e = Estimate(1, np.zeros(3), honest, Status.OK, "m", "", bound)
    # the monitor's covariance is the calibrated protection covariance, and it protects nothing further
    calibrated = UncertaintyCalibration("m", factor=2.0, floor_m=0.1).apply(e, "ok")
    assert np.allclose(calibrated.cov_m2, 4.0 * bound + 0.01 * np.eye(3)) and calibrated.protection_cov_m2 is None
    same = UncertaintyCalibration("m").apply(e, "ok")
    assert np.array_equal(same.cov_m2, bound) and same.protection_cov_m2 is None
    # a degraded verdict inflates both the same way; a lost one leaves no bound but "anywhere"
    params = IntegrityParams()
    for status in (Status.DEGRADED, Status.LOST):
        report = IntegrityReport(1, (CheckResult("c", status, 1.0, 0.5, "m", "r", cov_scale=3.0),))
        w = worsened(e, report, params)
        if status is Status.DEGRADED:
            add = params.degraded_sd_add_m ** 2
            assert np.allclose(w.cov_m2, 3.0 * honest + add * np.eye(3))
            assert np.allclose(w.protection_cov_m2, 3.0 * bound + add * np.eye(3))
        else:
            assert w.protection_cov_m2 is None and w.cov_m2[0, 0] > 100.0


def test_guard_falls_back_where_the_network_never_trained_and_says_so():
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    # trained only on the first 10 s of the circle: the rest of it is unknown ground
    support = _support_around(TRAJ, np.arange(0.0, 10.0, 0.1))
    fused = EkfWithLearned(RobustEkf(cell), _Learned(offset_m=(0.5, 0.0, 0.0)), LearnedGuard(support, None, (), 1.0))
    out = _run(fused, cell, recs)
    late = [e for e in out if 14e9 < e.t_ns < 26e9]
    assert all("never trained" in e.reason for e in late)
    alone = _run(RobustEkf(cell), cell, recs)
    for a, b in zip(alone, out):
        if 14e9 < a.t_ns < 26e9:
            assert np.array_equal(a.p_m, b.p_m)  # the filter's output, untouched


def test_guard_falls_back_on_persistent_disagreement_and_holds():
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    truth = S.truth_arrays(recs)
    # 0.25 m off with a claimed sd of 3 cm: small enough to slip through a single-tick gate now and then,
    # far outside what its calibrated variance allows on average
    biased = _Learned(offset_m=(0.25, 0.0, 0.0), sd_m=0.03)
    fused = EkfWithLearned(RobustEkf(cell), biased,
                           LearnedGuard(None, None, (), 1.0, GuardParams(gate_chi2=1e9, gate_chi2_healthy=1e9)))
    out = _run(fused, cell, recs)
    assert any("disagrees with the filter beyond its calibrated variance" in e.reason for e in out)
    # once the filter has converged (its early covariance is large enough to agree with anything) the
    # output is the filter's own
    late = [e for e in out if e.t_ns > 5e9]
    assert sum(" not used: " in e.reason for e in late) > 0.95 * len(late)
    m_fused = metrics(Track.from_estimates(late), *truth)
    m_alone = metrics(Track.from_estimates([e for e in _run(RobustEkf(cell), cell, recs) if e.t_ns > 5e9]), *truth)
    assert m_fused["rmse_3d_m"] < 1.1 * m_alone["rmse_3d_m"]


def test_guard_refuses_ranges_outside_the_training_range():
    guard = LearnedGuard(None, {"ranges_unit_min": [0.2, 0.2], "ranges_unit_max": [0.4, 0.4]}, ("A", "B"), 10.0)
    from hrc_localizer.frontend import RangeObs, TickInputs
    obs = {"A": RangeObs(0, "A", 3.0, 0.1), "B": RangeObs(0, "B", 9.0, 0.1)}  # B: 0.9 of the range scale
    inputs = TickInputs(0, (), obs, None, (), ())
    e = Estimate(0, np.zeros(3), np.eye(3) * 0.01, Status.OK, "f")
    use, why = guard.check(inputs, e, e)
    assert not use and "ranges from B outside the network's training range" in why


def test_a_range_unlike_any_in_training_makes_the_estimate_degraded_for_the_hold():
    """A metal NLOS burst on one anchor (+2 m for 0.5 s at 12 s) makes ranges the hand's workspace never
    produced: the guard refuses the network (as before) and the estimate is `degraded` from the first such
    range until the guard's fallback hold after the last; the same run without the burst stays as the
    filter says (no range is unusual)."""
    import dataclasses
    from firmware_io.records import RangeFrame
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    frames = [r for r in recs if isinstance(r, RangeFrame)]
    ids = sorted(S.PAPER_ANCHORS)
    scale_m = 10.0
    lo = [min(f.ranges_m[a] for f in frames if a in f.ranges_m) / scale_m for a in ids]
    hi = [max(f.ranges_m[a] for f in frames if a in f.ranges_m) / scale_m for a in ids]
    support = _support_around(TRAJ, np.arange(0.0, 30.0, 0.1))

    def fused():
        guard = LearnedGuard(support, {"ranges_unit_min": lo, "ranges_unit_max": hi}, tuple(ids), scale_m)
        return EkfWithLearned(RobustEkf(cell), _Learned(sd_m=0.03), guard)

    burst = (12e9, 12.5e9)
    biased = [dataclasses.replace(r, ranges_m={**r.ranges_m, ids[1]: r.ranges_m[ids[1]] + 2.0})
              if isinstance(r, RangeFrame) and burst[0] <= r.t_ns < burst[1] and ids[1] in r.ranges_m else r
              for r in recs]
    clean, attacked = _run(fused(), cell, recs), _run(fused(), cell, biased)
    assert not any("unlike any in this cell's training" in e.reason for e in clean)
    hold_ns = GuardParams().fallback_hold_s * 1e9
    inside = [e for e in attacked if burst[0] + 0.1e9 <= e.t_ns < burst[1] + hold_ns - 0.1e9]
    after = [e for e in attacked if e.t_ns > burst[1] + hold_ns + 0.5e9]
    assert inside and all(e.status is not Status.OK and "unlike any in this cell's training" in e.reason for e in inside)
    assert not any("unlike any in this cell's training" in e.reason for e in after)


def test_recommended_without_a_model_says_why(tmp_path, monkeypatch):
    from hrc_localizer.learned import manifest
    monkeypatch.setenv(manifest.MODELS_ENV, str(tmp_path))
    est, desc = recommended_estimator(_cell())
    assert isinstance(est, SnapshotSupervisor)
    assert "no geo-lstm model" in desc and "trained for this cell" in desc
    assert "z from the barometric height fusion" in desc  # coplanar anchors, two barometers


def test_recommended_picks_uwb_z_with_a_single_barometer(tmp_path, monkeypatch):
    from hrc_localizer.learned import manifest
    monkeypatch.setenv(manifest.MODELS_ENV, str(tmp_path))
    _, desc = recommended_estimator(S.make_cell(S.MIXED_ANCHORS, base_height_m=None, start_height_m=1.0))
    assert "z from UWB and the barometer" in desc


def test_recommended_with_the_shipped_model_says_which_and_why():
    import scenarios
    from hrc_localizer.cell import load_cell
    est, desc = recommended_estimator(load_cell(scenarios.default_cell_path()))
    if not isinstance(est, EkfWithLearned):
        pytest.skip(f"no shipped Geo-LSTM for the paper cell ({desc})")
    assert "geo-lstm-paper-lab.onnx" in desc and "sha256" in desc and "trained for cell 'paper-lab'" in desc


def test_a_fast_reach_the_network_never_saw_leaves_the_recommended_as_good_as_its_filter():
    """A 2.5 m/s reach back and forth across the paper cell (honest sensors, 5 cm range noise): the shipped
    Geo-LSTM, trained on the drill tasks and arm paths, is far off; the guard falls back to the filter, so
    the recommended estimator is as good as robust-ekf alone and says why on (almost) every tick."""
    import scenarios
    from hrc_localizer.cell import load_cell
    from hrc_localizer.methods import make_estimator
    cell = load_cell(scenarios.default_cell_path()).with_offsets({a: (0.0, 0.02, 0.1) for a in "ABCD"})
    rec, desc = recommended_estimator(cell)
    if not isinstance(rec, EkfWithLearned):
        pytest.skip(f"no shipped Geo-LSTM for the paper cell ({desc})")
    reach = S.Harmonic((-0.3, 0.0, 1.1), (1.0, 0.6, 0.15), (3.1, 3.1, 3.1), (0.0, 0.0, 0.0))
    recs = S.generate(S.PAPER_ANCHORS, reach, S.SynthConfig(duration_s=30.0, seed=21, range_sd_m=0.05,
                                                            baro_sd_pa=1.0, imu_acc_sd_mps2=0.05))
    truth = S.truth_arrays(recs)
    score = lambda est: metrics(Track.from_estimates(_run(est, cell, recs)), *truth)  # noqa: E731
    m_rec, m_ekf, m_net = score(rec), score(make_estimator("robust-ekf", cell)), score(make_estimator("geo-lstm", cell))
    assert m_net["rmse_3d_m"] > 3 * m_ekf["rmse_3d_m"]
    assert m_rec["rmse_3d_m"] <= 1.05 * m_ekf["rmse_3d_m"] and m_rec["p95_m"] <= 1.05 * m_ekf["p95_m"]
    assert rec.fallback_ticks > 0.9 * len(_run(make_estimator("robust-ekf", cell), cell, recs))


def test_a_filter_in_trouble_does_not_veto_a_network_that_is_right():
    """An anchor behind a body for 10 s (a persistent +0.4 m bias): the filter flags it and is not healthy,
    so a good network that disagrees with it more than the tight gate allows is still fused (its inputs are
    like its training), and the output is better than the filter's during the episode."""
    cell = _cell()
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, CFG)
    biased = [r if not (hasattr(r, "ranges_m") and 10e9 <= r.t_ns < 20e9 and "A" in r.ranges_m)
              else type(r)(r.t_ns, {**r.ranges_m, "A": r.ranges_m["A"] + 0.4}) for r in recs]
    support = _support_around(TRAJ, np.arange(0.0, 30.0, 0.1))
    ekf = RobustEkf(cell)
    fused = EkfWithLearned(RobustEkf(cell), _Learned(sd_m=0.03), LearnedGuard(support, None, (), 1.0))
    alone, out = _run(ekf, cell, biased), _run(fused, cell, biased)
    during = [i for i, e in enumerate(out) if 12e9 <= e.t_ns < 20e9]
    err_f = S.position_errors([alone[i] for i in during], TRAJ)
    err_n = S.position_errors([out[i] for i in during], TRAJ)
    assert np.sqrt(np.mean(err_n ** 2)) < 0.8 * np.sqrt(np.mean(err_f ** 2))
    assert sum(" not used" in out[i].reason for i in during) < 0.2 * len(during)


def test_guard_takes_a_position_that_is_not_a_number_as_unsupported(recwarn):
    from hrc_localizer.frontend import TickInputs
    guard = LearnedGuard({"voxel_m": 0.25, "origin_m": [0.0, 0.0, 0.0], "counts": {"0,0,0": 100}}, None, (), 1.0)
    nan = Estimate(0, np.full(3, np.nan), np.eye(3), Status.DEGRADED, "f")
    use, why = guard.check(TickInputs(0, (), {}, None, (), ()), nan, nan, filter_healthy=True)
    assert not use and "never trained" in why
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
