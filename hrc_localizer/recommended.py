"""Which estimator `locate` runs when no `--method` is given.

The recommended estimator is the robust EKF; when a learned Geo-LSTM model trained for this cell is
available (shipped in models/ or given with --model), the two are combined per tick by covariance
intersection (`robust-ekf+geo-lstm`, estimators/fused.py). Otherwise the EKF runs alone and says so.
"""
from __future__ import annotations

from hrc_localizer.cell import Cell
from hrc_localizer.estimators import Estimator, make_estimator
from hrc_localizer.estimators.fused import EkfWithLearned

RECOMMENDED = "recommended"


def recommended_estimator(cell: Cell, model_path: str | None = None) -> tuple[Estimator, str]:
    """(estimator, one-line description of the choice)."""
    try:
        from hrc_localizer.learned import find_model
    except ImportError:
        find_model = None
    path = model_path or (find_model(cell, "geo-lstm") if find_model is not None else None)
    if path is not None:
        learned = make_estimator("geo-lstm", cell, model=path)
        fused = EkfWithLearned(make_estimator("robust-ekf", cell), learned)
        return fused, f"{fused.method} (Geo-LSTM model {path}, sha256 {learned.sha256[:12]})"
    return make_estimator("robust-ekf", cell), "robust-ekf (no learned model trained for this cell: running without one)"
