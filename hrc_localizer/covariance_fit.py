"""The covariance factor `calibrate` fits for a cell: is the estimator's covariance honest on this cell's
own calibration log, and if it is too small, by how much?

The robust EKF's covariance rests on models (range noise, slow range errors, NLOS, the process noise) that
hold on average over the cells we have, not in every cell: on a real log of another lab the fraction of
ticks with the true position inside the 95 % ellipsoid can be 0.6-0.8 where it should be 0.95. A log with
motion-capture truth, the one `calibrate` is run on anyway, measures that directly, if it is measured the
way the cell will be used: with offsets calibrated on *other* data. Offsets fitted on the ticks they are
then checked on absorb the slow range errors of those ticks (on a synthetic log with slow errors of 0.2 m,
97 % inside in-sample, 69 % on another log of the same cell). So the fit is cross-validated in time: the
offsets are calibrated on the first half of the log and the estimator checked on the second, then the
other way round (the estimator always runs from the log's start: a single barometer is referenced to its
first second).

The estimator checked is the one the cell's recommended estimator is built on: the robust EKF supervised by
the snapshot fix, without a learned model. On every tick with truth that is not `lost`, the squared
Mahalanobis distance of the true position; the factor f puts `TARGET_INSIDE` of them inside the 95 %
ellipsoid of f^2 P (their quantile over the chi-square quantile, square-rooted), rounded up to 1e-4 (the
cell file keeps 4 decimals).

Widening and narrowing are not symmetric, because a narrower covariance is a smaller Z_d. A covariance is
widened as soon as fewer than 95 % are inside. It is narrowed only when more than `NARROW_ABOVE` are inside,
the top of the band an honest covariance falls in on the logs we have (0.90-0.98), and never by more than
`MIN_COVARIANCE_FACTOR`. Narrowing at all is for logs like seq5 of the RCV set, whose slow range errors
are common to its close anchors while the filter models them per anchor: 100 % of its ticks were inside.
Such a covariance makes Z_d larger than the errors warrant, which costs the cell productivity and protects
no one.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from firmware_io.records import RangeFrame
from hrc_localizer.cell import MIN_COVARIANCE_FACTOR, Cell, CovarianceFit
from hrc_localizer.errors import InputError
from hrc_localizer.estimate import Status
from hrc_localizer.evaluate import CHI2_3DOF_95, interpolate_truth
from hrc_localizer.sensor_log import SensorLog

TARGET_INSIDE = 0.95          # the fraction of ticks the 95 % ellipsoid should hold
NARROW_ABOVE = 0.98           # narrow only a covariance with more than this fraction inside (docstring)
MIN_TICKS = 200               # 10 s of 20 Hz ticks with truth: fewer measure no 95th percentile worth writing
MAX_FACTOR = 10.0             # beyond this the models are not merely optimistic: the fit is capped and says so
ROUND = 1e-4
# each half at least this long: real range errors stay for seconds (1-5 s on the logs we have), so a half of
# 16 s holds a few independent errors, too few for a 95th percentile (on UTIL's 33 s halves the factors of
# 16 s quarters came out at 1.4-1.9 where the half not calibrated on needed none)
MIN_HALF_S = 25.0


def mahalanobis2(err_m: np.ndarray, cov_m2: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances of errors (K, 3) under covariances (K, 3, 3); +inf under a singular
    covariance (never counted as inside)."""
    try:
        return np.einsum("ki,ki->k", err_m, np.linalg.solve(cov_m2, err_m[:, :, None])[:, :, 0])
    except np.linalg.LinAlgError:  # one singular matrix fails the batch: row by row
        return np.array([mahalanobis2(e[None], c[None])[0] if np.linalg.matrix_rank(c) == 3 else np.inf
                         for e, c in zip(err_m, cov_m2)])


def supervised_run(log: SensorLog, cell: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The supervised robust EKF (the recommended estimator without a learned model, and without `cell`'s
    `[covariance]`) over the whole log: tick times (K,) ns, positions (K, 3), covariances (K, 3, 3) and a
    mask of the `lost` ticks (K,)."""
    from hrc_localizer.estimators.fused import SnapshotSupervisor
    from hrc_localizer.estimators.robust_ekf import RobustEkf
    from hrc_localizer.pipeline import localize

    plain = replace(cell, covariance=None)
    out = localize(log.records, plain, SnapshotSupervisor(RobustEkf(plain)))
    return (np.array([e.t_ns for e in out], dtype=np.int64),
            np.array([e.p_m for e in out], dtype=float).reshape(-1, 3),
            np.array([e.cov_m2 for e in out], dtype=float).reshape(-1, 3, 3),
            np.array([e.status is Status.LOST for e in out], dtype=bool))


def checked_distances(log: SensorLog, cell: Cell, window_ns: tuple[int, int]) -> np.ndarray:
    """Squared Mahalanobis distances of the true position under the supervised robust EKF's covariance
    (`supervised_run`), on the ticks in [t0, t1) with truth that are not `lost`."""
    t, p, cov, lost = supervised_run(log, cell)
    truth, known = interpolate_truth(t, *log.truth())
    usable = (known & (t >= window_ns[0]) & (t < window_ns[1]) & ~lost
              & np.isfinite(p).all(axis=1) & np.isfinite(cov).all(axis=(1, 2)))
    return mahalanobis2(p[usable] - truth[usable], cov[usable])


def ranged_halves(log: SensorLog, window_ns: tuple[int, int] | None = None,
                  min_half_s: float = MIN_HALF_S) -> tuple[int, int, int] | str:
    """(t0, mid, t1) ns: the halves of the part of `window_ns` (default: the whole log) that has ranges, or
    why there are none worth checking on (each half shorter than `min_half_s`)."""
    t0, t1 = window_ns or (int(log.records[0].t_ns), int(log.records[-1].t_ns) + 1)
    # a log whose ranging starts late (the RCV logs start it when the tag takes off) would otherwise leave
    # one half with too few ranges to calibrate
    ranged = [r.t_ns for r in log.records if isinstance(r, RangeFrame) and t0 <= r.t_ns < t1]
    if ranged:
        t0, t1 = max(t0, int(ranged[0])), min(t1, int(ranged[-1]) + 1)
    if (t1 - t0) * 1e-9 < 2 * min_half_s:
        return f"the log's ranges span {(t1 - t0) * 1e-9:.1f} s, need {2 * min_half_s:.0f} s"
    return t0, (t0 + t1) // 2, t1


def fit_covariance(log: SensorLog, base_cell: Cell, name: str = "",
                   window_ns: tuple[int, int] | None = None) -> tuple[CovarianceFit | None, str]:
    """(the `[covariance]` fit for `base_cell` from `log`, or None when none is needed or possible; one line
    saying what was measured). Offsets are calibrated on each half of `window_ns` (default: the whole log)
    in turn and checked on the other half (module docstring). `name`: the log as `fitted_on` names it."""
    from hrc_localizer.calibrate import calibrate, calibrated_cell

    halves = ranged_halves(log, window_ns)
    if isinstance(halves, str):
        return None, f"covariance: not checked ({halves})"
    t0, mid, t1 = halves
    m2 = []
    for fit_on, check_on in (((t0, mid), (mid, t1)), ((mid, t1), (t0, mid))):
        half = replace(log, records=tuple(r for r in log.records if fit_on[0] <= r.t_ns < fit_on[1]))
        try:
            cell = calibrated_cell(base_cell, calibrate(half, base_cell))
        except InputError as exc:
            return None, f"covariance: not checked (a half of the log could not be calibrated: {exc.problem})"
        m2.append(checked_distances(log, cell, check_on))
    m2 = np.concatenate(m2)
    if len(m2) < MIN_TICKS:
        return None, f"covariance: not checked ({len(m2)} ticks with truth, need {MIN_TICKS})"
    inside = float(np.mean(m2 <= CHI2_3DOF_95))
    needed = math.sqrt(float(np.quantile(m2, TARGET_INSIDE)) / CHI2_3DOF_95)
    what = (f"{len(m2)} ticks checked with offsets from the other half, {100 * inside:.1f} % inside the 95 % "
            f"ellipsoid as estimated")
    if needed <= 1.0 and inside <= NARROW_ABOVE:
        return None, f"covariance: honest on this log ({what}): no factor"
    factor = min(max(math.ceil(needed / ROUND) * ROUND, MIN_COVARIANCE_FACTOR), MAX_FACTOR)
    capped = (f" (capped at {factor:g}: {needed:.2f} was needed)"
              if needed > MAX_FACTOR or needed < MIN_COVARIANCE_FACTOR else "")
    after = float(np.mean(m2 <= CHI2_3DOF_95 * factor * factor))
    fitted_on = f"{name or log.path}: {what}, {100 * after:.1f} % with the factor{capped}"
    return CovarianceFit(factor, fitted_on), f"covariance: factor {factor:.4f} ({fitted_on})"
