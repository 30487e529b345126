"""Is the uncertainty handed to the monitor honest? Z_d = k sigma_max + v_h age is meant to contain the hand
with the SSM confidence (99.9 %): measured against the simulator's truth, the fraction of monitor ticks at
which the TRUE hand lies farther than Z_d from the position the monitor judged must not exceed 1 - 0.999.

Counted over monitor ticks with a finite Z_d and truth (a stopped or lost hand has none: the monitor then
holds the robot at 0 regardless of Z_d)."""
from __future__ import annotations

import numpy as np


def zd_coverage(trace) -> dict:
    """{"zd_ticks": n, "zd_outside_fraction": f, "zd_worst": {"t_s", "error_m", "z_d_m"}} of a `LoopTrace`
    with truth; {} without truth or estimates."""
    zd = np.asarray(trace.sep_zd, dtype=float)
    idx = np.asarray(trace.hand_index, dtype=np.int64)
    if not len(trace.truth_t_ns) or not len(trace.est_t_ns) or not len(zd):
        return {}
    t = np.asarray(trace.t_ns, dtype=np.int64)
    truth_t = np.asarray(trace.truth_t_ns, dtype=np.int64)
    truth_p = np.asarray(trace.truth_p, dtype=float).reshape(-1, 3)
    inside = (t >= truth_t[0]) & (t <= truth_t[-1]) & (idx >= 0) & np.isfinite(zd)
    if not inside.any():
        return {}
    true_p = np.stack([np.interp(t[inside], truth_t, truth_p[:, i]) for i in range(3)], axis=1)
    judged = np.asarray(trace.est_p, dtype=float).reshape(-1, 3)[idx[inside]]
    err = np.linalg.norm(true_p - judged, axis=1)
    finite = np.isfinite(err)
    err, z = err[finite], zd[inside][finite]
    excess = err - z
    k = int(np.argmax(excess)) if len(excess) else 0
    return {"zd_ticks": int(len(err)), "zd_outside_fraction": float(np.mean(excess > 0)) if len(err) else 0.0,
            "zd_worst": None if not len(err) else {"t_s": float(t[inside][finite][k] / 1e9),
                                                   "error_m": float(err[k]), "z_d_m": float(z[k])}}
