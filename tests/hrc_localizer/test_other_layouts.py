"""The workflow a user of another lab follows, on cell layouts unlike the ones the parameters were chosen
on: `calibrate` on one run, the recommended estimator on another run of the same cell, scored against the
plain per-epoch fix (2-D Gauss-Newton at a fixed-weight EMA barometric height) and our own wls.

The runs have what real UWB has and the simulator's white noise lacks: slow range errors (0.10 m, 3 s
correlation), 5 % NLOS ranges, constant offsets, round-robin ranging; two barometers with noise and a
common drift; no IMU. Measured when written (calibrated on seed 1, scored on seed 2; docs/real-data.md):
the recommended estimator 34 % below the plain fix in RMSE and 35-39 % in P95, coverage 0.96-0.97. The
bounds below leave room for noise, not for a regression toward the plain fix or an overconfident
covariance."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hrc_localizer.benchmark.real_logs import PLAIN_FRONTEND
from hrc_localizer.calibrate import calibrate, calibrated_cell
from hrc_localizer.cell import RoomBox
from hrc_localizer.covariance_fit import CHI2_3DOF_95, fit_covariance, mahalanobis2
from hrc_localizer.evaluate import interpolate_truth
from hrc_localizer.methods import make_estimator
from hrc_localizer.pipeline import localize
from hrc_localizer.sensor_log import SensorLog
from tests.hrc_localizer import synth as S

LAYOUTS = {
    # 4 x 4 m, every anchor at its own height; the tag on the floor for 50 s, then flying
    "4x4, still on the floor first": (
        {"A": (-2.0, -2.0, 0.3), "B": (2.0, -2.0, 2.4), "C": (2.0, 2.0, 0.5), "D": (-2.0, 2.0, 2.6)},
        S.StillThen((0.6, -0.4, 0.08), 50.0, S.circle((0.0, 0.0, 1.2), 1.4, 14.0, z_amp_m=0.4)), 110.0),
    # 2 x 2 m: the tag flies mostly outside the anchors
    "2x2, the tag mostly outside": (
        {"A": (-1.0, -1.0, 0.4), "B": (1.0, -1.0, 1.9), "C": (1.0, 1.0, 0.5), "D": (-1.0, 1.0, 2.0)},
        S.circle((0.0, 0.0, 1.1), 1.3, 12.0, z_amp_m=0.4), 90.0),
}
BASE_HEIGHT_M = 1.0


def run_of(anchors, trajectory, duration_s: float, seed: int) -> SensorLog:
    cfg = S.SynthConfig(duration_s=duration_s, seed=seed, round_robin=True, range_rate_hz=40.0, range_sd_m=0.05,
                        range_corr_sd_m=0.10, range_corr_tau_s=3.0, nlos_prob=0.05, nlos_mean_m=0.3,
                        baro_sd_pa=1.2, drift_pa=lambda t: 0.03 * t, imu_rate_hz=None, base_height_m=BASE_HEIGHT_M,
                        offsets_m={k: 0.2 + 0.03 * i for i, k in enumerate(anchors)})
    return SensorLog(f"run-{seed}.csv", tuple(S.generate(anchors, trajectory, cfg)), tuple(anchors), (), True, True, False)


def calibrated_and_other(layout: str):
    """(the layout's cell calibrated on run 1, with its room and covariance factor; run 2 of it)."""
    anchors, trajectory, duration_s = LAYOUTS[layout]
    lo, hi = np.min(list(anchors.values()), axis=0) - 0.5, np.max(list(anchors.values()), axis=0) + 0.5
    base = replace(S.make_cell(anchors, base_height_m=BASE_HEIGHT_M),
                   room=RoomBox((lo[0], lo[1], 0.0), (hi[0], hi[1], 2.6)))
    calibration, other = run_of(anchors, trajectory, duration_s, 1), run_of(anchors, trajectory, duration_s, 2)
    cell = replace(calibrated_cell(base, calibrate(calibration, base)),
                   covariance=fit_covariance(calibration, base)[0])
    return cell, other


def estimates(log: SensorLog, cell, method: str | None, frontend=None):
    """(t_ns, positions, covariances, truth at t, truth known) of `method` over `log`."""
    kw = {} if frontend is None else {"frontend_params": frontend}
    out = localize(log.records, cell, make_estimator(method, cell), **kw)
    t = np.array([e.t_ns for e in out])
    truth, known = interpolate_truth(t, *log.truth())
    return t, np.array([e.p_m for e in out]), np.array([e.cov_m2 for e in out]), truth, known


def scored(log: SensorLog, cell, method: str | None, frontend=None) -> tuple[float, float, float]:
    """(3D RMSE, P95, fraction inside the 95 % ellipsoid) after the first 2 s."""
    t, p, cov, truth, known = estimates(log, cell, method, frontend)
    ok = known & np.isfinite(p).all(axis=1) & (t > 2e9)
    err = p[ok] - truth[ok]
    n = np.linalg.norm(err, axis=1)
    return (float(np.sqrt(np.mean(n * n))), float(np.percentile(n, 95)),
            float(np.mean(mahalanobis2(err, cov[ok]) <= CHI2_3DOF_95)))


@pytest.mark.parametrize("layout", LAYOUTS)
def test_calibrated_on_one_run_the_default_beats_the_plain_fix_on_another(layout):
    cell, other = calibrated_and_other(layout)
    plain_rmse, plain_p95, _ = scored(other, cell, "wls", PLAIN_FRONTEND)
    wls_rmse, _, _ = scored(other, cell, "wls")
    rmse, p95, inside = scored(other, cell, None)
    assert rmse <= 0.8 * plain_rmse and p95 <= 0.8 * plain_p95, (rmse, plain_rmse, p95, plain_p95)
    assert rmse < wls_rmse
    assert 0.90 <= inside <= 0.99


def errors_while(log: SensorLog, cell, method: str | None, t0_s: float, t1_s: float, frontend=None) -> np.ndarray:
    """(n, 3) estimate minus truth over the ticks in [t0_s, t1_s]."""
    t, p, _cov, truth, known = estimates(log, cell, method, frontend)
    ok = known & np.isfinite(p).all(axis=1) & (t >= t0_s * 1e9) & (t <= t1_s * 1e9)
    return p[ok] - truth[ok]


def test_a_still_tag_is_held_without_more_bias_or_error_than_the_plain_fix():
    """Issue 13's "still tags": the tag lies on the floor for 50 s (the first layout) with slow range errors
    and NLOS. Over the still phase (after 2 s) the recommended estimator's horizontal bias (the mean error's
    length) and its RMSE are no worse than the plain per-epoch fix's: the filter does not drift while the
    tag rests. (A lab's recording showed a 0.45 m bias there.)"""
    cell, other = calibrated_and_other("4x4, still on the floor first")
    ours, plain = (errors_while(other, cell, m, 2.0, 49.0, f) for m, f in ((None, None), ("wls", PLAIN_FRONTEND)))
    bias, plain_bias = (float(np.linalg.norm(e[:, :2].mean(axis=0))) for e in (ours, plain))
    rmse, plain_rmse = (float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) for e in (ours, plain))
    print(f"\nstill 47 s: horizontal bias {bias:.3f} m (plain fix {plain_bias:.3f}), RMSE {rmse:.3f} m ({plain_rmse:.3f})")
    assert bias <= plain_bias + 0.01 and bias < 0.10
    assert rmse <= plain_rmse
