"""Learned estimators: the range-only LSTM ([10]) and the Geo-LSTM (paper Sec. III-C).

Training (PyTorch, the `train` extra) lives in `model_torch` / `training`; everything else here is
torch-free and serves exported ONNX models with ONNX Runtime (`runtime`); `find_model(cell, kind)` finds a
shipped model for a cell. `hrc_localizer.methods` makes the `lstm` and `geo-lstm` methods from them.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["find_model", "KINDS"]

KINDS = ("lstm", "geo-lstm")


def find_model(cell, kind: str, directory: str | Path | None = None) -> Path | None:
    """Path of the shipped `kind` model whose manifest matches `cell`, or None (see manifest.find_model)."""
    from hrc_localizer.learned.manifest import find_model as _find
    return _find(cell, kind, directory)
