"""The anchor frame aligned to the truth's frame: a shift of every anchor that `calibrate` fits from
motion-capture truth, kept only where it makes the positions better on data it was not fitted on.

Why. The anchors' surveyed positions and the frame the truth (and the robot) are given in do not agree
exactly, a tag's antenna sits some centimetres from the tracked body's origin, and the range errors of a
real tag depend on its direction from the anchor. All of these make the range residual (raw range - true
distance) a function of the unit vector u from the anchor to the tag, which a per-anchor offset cannot
absorb. Measured on the real logs, each half fitted on its own:
- RCV seq1: every anchor's own fit moves it +0.11..+0.18 m in x, in both halves alike, and makes the other
  half's range residuals 10-30 % smaller (rms);
- UTIL, RCV seq2 / seq5: per-anchor fits are unstable (up to several metres where the tag saw an anchor
  from few directions), a common shift is not (the halves agree within 0.05 m).
So the model is the smallest one that captures it, a common translation T of the anchor frame:
    residual_ij = b_j - u_ij . T + e_ij
with a per-anchor change of offset b_j. A translation keeps the anchors' geometry (anchors on one line stay
on it: per-anchor shifts broke RCV seq5's line and its localisation, 4.4 m RMSE).

Fit: Huber-weighted least squares (iterated, the scale from the MAD), with a prior N(0, PRIOR_SD_M^2) on
each coordinate of T. Real range errors stay for seconds, so the data count as one independent sample per
anchor per `CORRELATION_S`, not one per range: the prior is weighed against what the log really holds.

Kept only where it helps, cross-validated in time as the covariance factor is (`covariance_fit`): on each
half of the log, T fitted and the offsets calibrated with and without it; the supervised robust EKF run
over the whole log and scored against the truth on the other half; T is kept when the pooled 3-D RMSE is
at least `MIN_GAIN` lower with it, then fitted again on the whole log. A shift can fit the ranges better
and the positions worse, so the check is on positions. Only with motion capture: a handful of still points
sees each anchor from too few directions to tell a shift from an offset. docs/calibration.md has what it
did on every real log.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.evaluate import interpolate_truth
from hrc_localizer.sensor_log import SensorLog

PRIOR_SD_M = 0.1        # prior sd of each coordinate of the shift (survey errors of a few cm to 0.2 m)
CORRELATION_S = 2.0     # real range errors last 1-5 s: one independent residual per anchor per this long
HUBER_K = 1.5           # Huber threshold in robust sd (NLOS ranges are long-tailed)
MIN_GAIN = 0.02         # keep the shift when the other half's RMSE falls by at least this fraction
MAX_SHIFT_M = 0.5       # a larger shift is not a survey error: the cell or the truth is wrong (not applied)
MIN_HALF_S = 15.0       # each half of the cross-check at least this long (it compares RMSEs, not a 95th percentile)
MIN_RANGES = 50         # ranges with truth needed to fit a shift at all
N_ITER = 10


@dataclass(frozen=True)
class FrameShift:
    """A fitted shift of the anchor frame (m) and the cross-check's RMSE without and with it (m)."""

    shift_m: tuple[float, float, float]
    rmse_without_m: float
    rmse_with_m: float

    def line(self) -> str:
        s = ", ".join(f"{v:+.3f}" for v in self.shift_m)
        return (f"anchor frame: shifted by ({s}) m: on the half not fitted on, the supervised EKF's RMSE "
                f"{self.rmse_without_m:.3f} -> {self.rmse_with_m:.3f} m")


def shifted(cell: Cell, shift_m) -> Cell:
    """`cell` with every anchor moved by `shift_m` (3,)."""
    d = np.asarray(shift_m, dtype=float)
    return replace(cell, anchors=tuple(replace(a, position_m=tuple(round(float(v), 4) for v in np.asarray(a.position_m) + d))
                                       for a in cell.anchors))


def _design(log: SensorLog, cell: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X (N, J + 3), residual (N,), anchor index (N,)) over the plausible ranges with truth: columns one
    per anchor (its offset change) and -u (the shift)."""
    from hrc_localizer.calibrate import plausible_anchor_ranges
    truth_t, truth_p = log.truth()
    ranges = plausible_anchor_ranges(log, cell)
    J = len(cell.anchors)
    xs, ys, js = [], [], []
    for j, anchor in enumerate(cell.anchors):
        ar = ranges[anchor.id]
        p, known = interpolate_truth(ar.t_ns, truth_t, truth_p)
        d = p[known] - np.asarray(anchor.position_m, dtype=float)
        dist = np.linalg.norm(d, axis=1)
        use = dist > 1e-3
        x = np.zeros((int(use.sum()), J + 3))
        x[:, j] = 1.0
        x[:, J:] = -d[use] / dist[use, None]
        xs.append(x)
        ys.append(ar.range_m[known][use] - anchor.range_offset_m - dist[use])
        js.append(np.full(int(use.sum()), j))
    return np.vstack(xs), np.concatenate(ys), np.concatenate(js)


def fit_shift(log: SensorLog, cell: Cell) -> np.ndarray | None:
    """The shift T (3,) of the anchor frame that best explains the log's range residuals against its truth
    (module docstring), or None with fewer than `MIN_RANGES` ranges with truth."""
    X, y, j = _design(log, cell)
    if len(y) < MIN_RANGES:
        return None
    J = len(cell.anchors)
    truth_t = log.truth()[0]
    span_s = (int(truth_t[-1]) - int(truth_t[0])) * 1e-9
    n_independent = max(span_s / CORRELATION_S, 1.0) * max(len(np.unique(j)), 1)
    prior = np.diag([1.0] * J + [1.0 / PRIOR_SD_M ** 2] * 3)  # (offset changes: 1 m sd, only for anchors without data)
    coef = np.zeros(J + 3)
    for _ in range(N_ITER):
        e = y - X @ coef
        scale = max(1.4826 * float(np.median(np.abs(e - np.median(e)))), 1e-3)
        w = np.minimum(1.0, HUBER_K * scale / np.maximum(np.abs(e), 1e-12))
        w *= n_independent / (w.sum() * scale ** 2)  # the data weigh as n_independent samples of sd `scale`
        coef = np.linalg.solve((X * w[:, None]).T @ X + prior, (X * w[:, None]).T @ y)
    return coef[J:]


def _rmse_on(log: SensorLog, cell: Cell, window_ns: tuple[int, int]) -> tuple[float, int]:
    """(sum of squared 3-D errors, ticks) of the supervised robust EKF on `cell` over the whole log, scored on
    the ticks in `window_ns` with truth."""
    from hrc_localizer.covariance_fit import supervised_run
    t, p, _cov, _lost = supervised_run(log, cell)
    truth, known = interpolate_truth(t, *log.truth())
    use = known & (t >= window_ns[0]) & (t < window_ns[1]) & np.isfinite(p).all(axis=1)
    return float(np.sum((p[use] - truth[use]) ** 2)), int(use.sum())


def check_shift(log: SensorLog, base_cell: Cell, window_ns: tuple[int, int] | None = None) -> tuple[FrameShift | None, str]:
    """(the shift to apply to `base_cell`, fitted on `window_ns` of `log`, or None; one line saying what was
    measured). The halves are `covariance_fit.ranged_halves`'; offsets are calibrated on the same half as
    the shift (module docstring)."""
    from hrc_localizer.calibrate import calibrate, calibrated_cell
    from hrc_localizer.covariance_fit import ranged_halves

    halves = ranged_halves(log, window_ns, MIN_HALF_S)
    if isinstance(halves, str):
        return None, f"anchor frame: not checked ({halves})"
    t0, mid, t1 = halves
    sums = {False: [0.0, 0], True: [0.0, 0]}
    for fit_on, check_on in (((t0, mid), (mid, t1)), ((mid, t1), (t0, mid))):
        half = replace(log, records=tuple(r for r in log.records if fit_on[0] <= r.t_ns < fit_on[1]))
        try:
            shift = fit_shift(half, base_cell)
            if shift is None:
                return None, "anchor frame: not checked (a half has too few ranges with truth)"
            for with_shift in (False, True):
                cell = shifted(base_cell, shift) if with_shift else base_cell
                sq, n = _rmse_on(log, calibrated_cell(cell, calibrate(half, cell)), check_on)
                sums[with_shift][0] += sq
                sums[with_shift][1] += n
        except InputError as exc:
            return None, f"anchor frame: not checked (a half of the log could not be calibrated: {exc.problem})"
    if min(n for _, n in sums.values()) == 0:
        return None, "anchor frame: not checked (no tick with truth in a half)"
    without, with_ = (math.sqrt(sums[k][0] / sums[k][1]) for k in (False, True))
    what = f"on the half not fitted on, the supervised EKF's RMSE {without:.3f} m as surveyed, {with_:.3f} m shifted"
    if with_ > (1.0 - MIN_GAIN) * without:
        return None, f"anchor frame: as surveyed ({what}; a shift is kept only {100 * MIN_GAIN:.0f} % better)"
    window = replace(log, records=tuple(r for r in log.records if t0 <= r.t_ns < t1))
    shift = fit_shift(window, base_cell)  # only for a shift that is kept: refitted on the whole window
    if shift is None or float(np.linalg.norm(shift)) > MAX_SHIFT_M:
        size = "-" if shift is None else f"{float(np.linalg.norm(shift)):.2f} m"
        return None, (f"anchor frame: as surveyed (the shift fitted on the whole log, {size}, is beyond "
                      f"{MAX_SHIFT_M} m: check the anchors' survey and the truth's frame)")
    fs = FrameShift(tuple(float(v) for v in shift), without, with_)
    return fs, fs.line()
