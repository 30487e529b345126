"""Benchmark metrics, written independently of `hrc_localizer.evaluate` so that the headline numbers
are a second implementation (tests/benchmark checks that both agree on fixtures).

Conventions (all distances in metres, times in nanoseconds):
- truth is linearly interpolated to each estimate tick; a tick is scored only when truth samples exist
  on both sides within `max_gap_s` (0.1 s) of it (or one coincides with it) and the estimate is finite;
- 3D error = Euclidean norm of (estimate - truth); RMSE = sqrt(mean(error^2));
- quantiles use linear interpolation between order statistics (Hyndman-Fan type 7);
- coverage_95 = fraction of scored ticks with squared Mahalanobis distance e^T C^-1 e <= 7.81
  (chi-square, 3 degrees of freedom, 95 %), C the estimate's own covariance;
- improvement of `ours` over `other` = (RMSE_other - RMSE_ours) / RMSE_other (docs/errata.md, item 8).
"""
from __future__ import annotations

import math

import numpy as np

CHI2_3_95 = 7.814727903251178  # chi-square quantile, 3 dof, p = 0.95
MAX_TRUTH_GAP_S = 0.1


def truth_at(t_ns: np.ndarray, truth_t_ns: np.ndarray, truth_p_m: np.ndarray,
             max_gap_s: float = MAX_TRUTH_GAP_S) -> tuple[np.ndarray, np.ndarray]:
    """Truth (N, 3) linearly interpolated at `t_ns` (N,), and the mask of ticks where it is known."""
    t = np.asarray(t_ns, dtype=np.int64)
    tt = np.asarray(truth_t_ns, dtype=np.int64)
    tp = np.asarray(truth_p_m, dtype=float).reshape(-1, 3)
    out = np.full((len(t), 3), np.nan)
    known = np.zeros(len(t), dtype=bool)
    if len(tt) == 0 or len(t) == 0:
        return out, known
    gap = max_gap_s * 1e9
    hi = np.searchsorted(tt, t, side="left")          # first truth sample at or after t
    for i, (ti, h) in enumerate(zip(t, hi)):
        if h < len(tt) and tt[h] == ti:
            out[i], known[i] = tp[h], True
            continue
        if h == 0 or h == len(tt):
            continue                                    # outside the truth span
        t0, t1 = tt[h - 1], tt[h]
        if ti - t0 > gap or t1 - ti > gap:
            continue                                    # truth dropout around this tick
        w = (ti - t0) / (t1 - t0)
        out[i] = (1.0 - w) * tp[h - 1] + w * tp[h]
        known[i] = True
    return out, known


def quantile(x: np.ndarray, q: float) -> float:
    """Type-7 quantile of a 1-D sample, written out (no numpy.percentile)."""
    s = sorted(float(v) for v in x)
    if not s:
        return float("nan")
    h = (len(s) - 1) * q
    lo = math.floor(h)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (h - lo) * (s[hi] - s[lo])


def rmse(v: np.ndarray) -> float:
    """Root mean square of a 1-D array (NaN when empty)."""
    v = np.asarray(v, dtype=float)
    return float(math.sqrt(float(np.sum(v * v)) / len(v))) if len(v) else float("nan")


def scored_errors(t_ns, p_m, truth_t_ns, truth_p_m, max_gap_s: float = MAX_TRUTH_GAP_S):
    """(error vectors (K, 3) of the scored ticks, mask (N,) of scored ticks)."""
    p = np.asarray(p_m, dtype=float).reshape(-1, 3)
    truth, known = truth_at(t_ns, truth_t_ns, truth_p_m, max_gap_s)
    ok = known & np.isfinite(p).all(axis=1)
    return p[ok] - truth[ok], ok


def mahalanobis2(e: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance per row: e (K, 3), cov (K, 3, 3) -> (K,). Singular or non-finite
    covariances give +inf (never counted as covered)."""
    out = np.full(len(e), np.inf)
    for i in range(len(e)):
        c = cov[i]
        if not np.isfinite(c).all():
            continue
        try:
            out[i] = float(e[i] @ np.linalg.solve(c, e[i]))
        except np.linalg.LinAlgError:
            pass
    return out


def summary(e: np.ndarray, m2: np.ndarray | None = None) -> dict:
    """Headline statistics of scored error vectors e (K, 3) and optional squared Mahalanobis m2 (K,)."""
    n3 = np.sqrt(np.sum(e * e, axis=1)) if len(e) else np.zeros(0)
    q1, med, q3, p95 = (quantile(n3, q) for q in (0.25, 0.5, 0.75, 0.95))
    out = {"n_scored": int(len(e)),
           "rmse_3d_m": rmse(n3),
           "rmse_x_m": rmse(e[:, 0]) if len(e) else float("nan"),
           "rmse_y_m": rmse(e[:, 1]) if len(e) else float("nan"),
           "rmse_z_m": rmse(e[:, 2]) if len(e) else float("nan"),
           "median_m": med, "iqr_m": q3 - q1, "p95_m": p95,
           "max_m": float(n3.max()) if len(n3) else float("nan")}
    if m2 is not None:
        out["coverage_95"] = float(np.mean(m2 <= CHI2_3_95)) if len(m2) else float("nan")
    return out


def improvement(rmse_ours: float, rmse_other: float) -> float:
    """(RMSE_other - RMSE_ours) / RMSE_other: positive when ours is better (docs/errata.md, item 8)."""
    if not (rmse_other > 0) or not math.isfinite(rmse_ours):
        return float("nan")
    return (rmse_other - rmse_ours) / rmse_other


def ranksum_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Wilcoxon rank-sum p between two samples of per-tick 3D errors (scipy.stats.ranksums,
    normal approximation). NaN when either sample is empty. Note: per-tick errors are autocorrelated,
    so this p overstates significance (as in the paper's use of it)."""
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    from scipy.stats import ranksums
    return float(ranksums(a, b).pvalue)
