"""Learned estimators: the range-only LSTM ([10]) and the Geo-LSTM (paper Sec. III-C).

Training (PyTorch, the `train` extra) lives in `model_torch` / `training`; everything else here is
torch-free and serves exported ONNX models with ONNX Runtime (`runtime`); `find_model(cell, kind)` finds a
shipped model for a cell and says why. `hrc_localizer.methods` makes the `lstm` and `geo-lstm` methods from
them.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["find_model", "make_learned", "KINDS"]

KINDS = ("lstm", "geo-lstm")


def find_model(cell, kind: str, directory: str | Path | None = None):
    """The shipped `kind` model for `cell` and why (`ModelChoice`; see manifest.find_model)."""
    from hrc_localizer.learned.manifest import find_model as _find
    return _find(cell, kind, directory)


def make_learned(kind: str, cell, model: str | Path | None = None):
    """The streaming estimator of a `kind` model (`model`, or the shipped one for `cell`). Imported here so
    that listing methods does not load ONNX Runtime."""
    from hrc_localizer.learned.runtime import GeoLstmEstimator, LstmEstimator
    return (GeoLstmEstimator if kind == "geo-lstm" else LstmEstimator)(cell, model=model)
