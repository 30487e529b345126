"""Which estimator `locate` runs when no `--method` is given.

The recommended estimator is the robust EKF; when a learned Geo-LSTM model trained for this cell is
available (shipped in models/ or given with --model), its output is fused into the EKF as a position
measurement (`robust-ekf+geo-lstm`). Otherwise the EKF runs alone and says so.
"""
from __future__ import annotations

from hrc_localizer.cell import Cell
from hrc_localizer.estimators import Estimator, make_estimator

RECOMMENDED = "recommended"


def recommended_estimator(cell: Cell, model_path: str | None = None) -> tuple[Estimator, str]:
    """(estimator, one-line description of the choice)."""
    try:
        from hrc_localizer.learned import fused_estimator  # optional: learned models
    except ImportError:
        fused_estimator = None
    if fused_estimator is not None:
        fused = fused_estimator(cell, model_path)
        if fused is not None:
            return fused
    return make_estimator("robust-ekf", cell), "robust-ekf (no learned model trained for this cell: running without one)"
