"""The paper's published numbers (Table III and Sec. IV-B, as restated in docs/errata.md), for the table's
"paper" column. 3D RMSE in metres, keyed by suite, run index (0-based) and method name."""
from __future__ import annotations

# Table III: Seq 1-3, each one experiment of the three drill tasks.
DRILL_TASKS = {
    "geo-lstm": (0.105, 0.104, 0.100),
    "wls": (0.176, 0.158, 0.170),
    "lskf": (0.200, 0.170, 0.186),
    "sgl": (0.169, 0.162, 0.154),
    "lstm": (0.150, 0.150, 0.149),
}
# Sec. IV-B: Geo-LSTM on the three robot-arm trajectories (no baselines published).
ARM_TRAJECTORIES = {"geo-lstm": (0.090, 0.089, 0.092)}
# Sec. IV-C: average improvements of Geo-LSTM over three runs (fraction).
DRILL_AVG_IMPROVEMENT = {"wls": 0.3860, "lskf": 0.4414, "lstm": 0.3120}

PAPER = {"drill-tasks": DRILL_TASKS, "arm-trajectories": ARM_TRAJECTORIES}


def paper_rmse(suite: str, method: str, run_index: int | None) -> float | None:
    """Published 3D RMSE (m) of `method` in run `run_index` (None: the mean over the runs), else None."""
    vals = PAPER.get(suite, {}).get(method)
    if vals is None:
        return None
    if run_index is None:
        return sum(vals) / len(vals)
    return vals[run_index] if 0 <= run_index < len(vals) else None
