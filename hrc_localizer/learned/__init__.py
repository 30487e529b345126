"""Learned estimators: the range-only LSTM ([10]) and the Geo-LSTM (paper Sec. III-C).

Training (PyTorch, the `train` extra) lives in `model_torch` / `training`; everything else here is
torch-free and serves exported ONNX models with ONNX Runtime. `register(ESTIMATORS)` adds the `lstm` and
`geo-lstm` methods to the estimator registry; `find_model(cell, kind)` finds a shipped model for a cell.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

__all__ = ["register", "find_model", "KINDS"]

KINDS = ("lstm", "geo-lstm")


def find_model(cell, kind: str, directory: str | Path | None = None) -> Path | None:
    """Path of the shipped `kind` model whose manifest matches `cell`, or None (see manifest.find_model)."""
    from hrc_localizer.learned.manifest import find_model as _find
    return _find(cell, kind, directory)


def _factory(kind: str) -> Callable[..., Any]:
    def make(cell, model: str | Path | None = None, model_path: str | Path | None = None, **_ignored):
        # Imported here so that listing methods does not load ONNX Runtime.
        from hrc_localizer.learned.runtime import GeoLstmEstimator, LstmEstimator
        cls = GeoLstmEstimator if kind == "geo-lstm" else LstmEstimator
        return cls(cell, model=model if model is not None else model_path)
    return make


def register(estimators: dict) -> None:
    """Add `lstm` and `geo-lstm` to an estimator registry (name -> (factory(cell, model=None, **kw), text)).
    `model` (or `model_path`) is the `--model MODEL.onnx` path; without it the shipped model matching the
    cell is used. Other keyword arguments are ignored."""
    estimators["lstm"] = (_factory("lstm"), "range-only LSTM ([10]) via ONNX Runtime (--model or the shipped model)")
    estimators["geo-lstm"] = (_factory("geo-lstm"), "Geo-LSTM (ranges + SGL prior) via ONNX Runtime "
                                                    "(--model or the shipped model)")
