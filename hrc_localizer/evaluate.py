"""Accuracy and consistency metrics of an estimate track against ground truth (`evaluate`, docs/formats.md section 4).

Truth is linearly interpolated to each estimate time; ticks farther than `max_truth_gap_s` from a truth
sample on either side are not scored (mocap dropouts). Ticks without a position (NaN, status lost) are not
in the error statistics but are counted (`n_no_position`) and count as failures in `frac_over_0_3m`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHI2_3DOF_95 = 7.814727903251178  # 95 % quantile of chi-square with 3 degrees of freedom


@dataclass(frozen=True, eq=False)
class Track:
    """Estimates as arrays: t_ns (N,), p_m (N, 3), cov_m2 (N, 3, 3), status (N,) words."""

    t_ns: np.ndarray
    p_m: np.ndarray
    cov_m2: np.ndarray
    status: np.ndarray

    @classmethod
    def from_estimates(cls, estimates) -> "Track":
        return cls(np.array([e.t_ns for e in estimates], dtype=np.int64),
                   np.array([e.p_m for e in estimates], dtype=float).reshape(-1, 3),
                   np.array([e.cov_m2 for e in estimates], dtype=float).reshape(-1, 3, 3),
                   np.array([str(e.status) for e in estimates]))


def interpolate_truth(t_ns: np.ndarray, truth_t_ns: np.ndarray, truth_p_m: np.ndarray,
                      max_gap_s: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Truth at `t_ns` and a mask of the times where it is known."""
    if len(truth_t_ns) == 0:
        return np.full((len(t_ns), 3), np.nan), np.zeros(len(t_ns), bool)
    p = np.stack([np.interp(t_ns, truth_t_ns, truth_p_m[:, k]) for k in range(3)], axis=1)
    idx = np.searchsorted(truth_t_ns, t_ns)
    before = truth_t_ns[np.clip(idx - 1, 0, len(truth_t_ns) - 1)]
    after = truth_t_ns[np.clip(idx, 0, len(truth_t_ns) - 1)]
    exact = truth_t_ns[np.clip(idx, 0, len(truth_t_ns) - 1)] == t_ns
    gap_ns = max_gap_s * 1e9
    ok = ((t_ns - before <= gap_ns) & (after - t_ns <= gap_ns) & (t_ns >= truth_t_ns[0]) & (t_ns <= truth_t_ns[-1])) | exact
    return p, ok


def errors(track: Track, truth_t_ns: np.ndarray, truth_p_m: np.ndarray, max_truth_gap_s: float = 0.1):
    """Per-tick error vectors (N, 3) and the mask of scored ticks."""
    truth, known = interpolate_truth(track.t_ns, truth_t_ns, truth_p_m, max_truth_gap_s)
    return track.p_m - truth, known


def metrics(track: Track, truth_t_ns: np.ndarray, truth_p_m: np.ndarray, max_truth_gap_s: float = 0.1) -> dict:
    err, known = errors(track, truth_t_ns, truth_p_m, max_truth_gap_s)
    has_pos = np.all(np.isfinite(track.p_m), axis=1)
    scored = known & has_pos
    e = err[scored]
    norm = np.linalg.norm(e, axis=1)
    out: dict = {"n_ticks": int(len(track.t_ns)), "n_scored": int(scored.sum()),
                 "n_no_position": int((known & ~has_pos).sum())}
    if len(norm) == 0:
        out["error"] = "no tick has both an estimate and truth"
        return out
    q1, med, q3, p95, p99 = np.percentile(norm, [25, 50, 75, 95, 99])
    out.update({
        "rmse_3d_m": float(np.sqrt(np.mean(norm ** 2))),
        "rmse_x_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "rmse_y_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "rmse_z_m": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        "median_m": float(med), "iqr_m": float(q3 - q1),
        "p95_m": float(p95), "p99_m": float(p99), "max_m": float(norm.max()),
        "frac_over_0_3m": float(((norm > 0.3).sum() + out["n_no_position"]) / (len(norm) + out["n_no_position"])),
    })
    cov = track.cov_m2[scored]
    try:
        m2 = np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0])
        out["coverage_95"] = float(np.mean(m2 <= CHI2_3DOF_95))
        out["mean_nees"] = float(np.mean(m2))
    except np.linalg.LinAlgError:
        out["coverage_95"] = float("nan")
    statuses, counts = np.unique(track.status, return_counts=True)
    out["status_fraction"] = {str(s): float(c / len(track.status)) for s, c in zip(statuses, counts)}
    return out
