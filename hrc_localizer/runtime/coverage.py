"""Is the uncertainty handed to the monitor honest? Z_d is meant to bound the hand's position error with the
SSM confidence (99.9 %): measured against the simulator's truth, the fraction of monitor ticks at which the
TRUE hand lies beyond Z_d from the position the monitor judged must not exceed 1 - 0.999. "Beyond" in the
sense the monitor relied on (`MonitorParams.z_d_along`): with Z_d along the normal (k_along sqrt(n' P n) +
v_h age), the true hand closer to the robot along the judged pair's normal n than Z_d allows, i.e.
n . (judged - true) > Z_d (the part of the error that shrinks the distance); with the largest axis
(k sigma_max + v_h age), |judged - true| > Z_d.

Counted over monitor ticks with a finite Z_d and truth (a stopped or lost hand has none: the monitor then
holds the robot at 0 regardless of Z_d)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class ZdTicks(NamedTuple):
    """The monitor ticks coverage counts: time (ns), true error of the judged position (m; along the normal,
    signed, or its norm: module doc), the Z_d the monitor used (m), the judged estimate's sd in the same
    sense (m: sqrt(n' P n), or sqrt of P's largest eigenvalue) and the hand status it carried."""

    t_ns: np.ndarray
    err_m: np.ndarray
    z_d_m: np.ndarray
    sigma_m: np.ndarray
    status: np.ndarray


def zd_ticks(trace) -> ZdTicks | None:
    """The counted ticks of a `LoopTrace` with truth (see module doc); None without truth or estimates."""
    zd = np.asarray(trace.sep_zd, dtype=float)
    idx = np.asarray(trace.hand_index, dtype=np.int64)
    if not len(trace.truth_t_ns) or not len(trace.est_t_ns) or not len(zd):
        return None
    t = np.asarray(trace.t_ns, dtype=np.int64)
    truth_t = np.asarray(trace.truth_t_ns, dtype=np.int64)
    truth_p = np.asarray(trace.truth_p, dtype=float).reshape(-1, 3)
    inside = (t >= truth_t[0]) & (t <= truth_t[-1]) & (idx >= 0) & np.isfinite(zd)
    if not inside.any():
        return None
    t, idx = t[inside], idx[inside]
    true_p = np.stack([np.interp(t, truth_t, truth_p[:, i]) for i in range(3)], axis=1)
    e = np.asarray(trace.est_p, dtype=float).reshape(-1, 3)[idx] - true_p
    cov = np.asarray(trace.est_cov, dtype=float).reshape(-1, 3, 3)
    if trace.zd_along == "normal":
        n = np.asarray(trace.sep_normal, dtype=float).reshape(-1, 3)[inside]
        err = np.einsum("ij,ij->i", n, e)
        sigma = np.sqrt(np.maximum(np.einsum("ij,ijk,ik->i", n, cov[idx], n), 0.0))
    else:
        err = np.linalg.norm(e, axis=1)
        sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(cov)[:, -1], 0.0))[idx]
    status = np.asarray(trace.est_status)[idx]
    finite = np.isfinite(err)
    return ZdTicks(t[finite], err[finite], zd[inside][finite], sigma[finite], status[finite])


def zd_coverage(trace) -> dict:
    """{"zd_ticks": n, "zd_outside_fraction": f, "zd_worst": {"t_s", "error_m", "z_d_m"}} of a `LoopTrace`
    with truth; {} without truth or estimates."""
    ticks = zd_ticks(trace)
    if ticks is None:
        return {}
    n = len(ticks.err_m)
    if not n:
        return {"zd_ticks": 0, "zd_outside_fraction": 0.0, "zd_worst": None}
    excess = ticks.err_m - ticks.z_d_m
    k = int(np.argmax(excess))
    return {"zd_ticks": n, "zd_outside_fraction": float(np.mean(excess > 0)),
            "zd_worst": {"t_s": float(ticks.t_ns[k] / 1e9), "error_m": float(ticks.err_m[k]),
                         "z_d_m": float(ticks.z_d_m[k])}}
