"""Learned-model inference with ONNX Runtime, and the streaming `lstm` / `geo-lstm` estimators (torch-free).

ONNX Runtime is pinned as docs/facts.md recommends (results are not promised bit-exact across builds or
providers): the CPU execution provider, one intra-op and one inter-op thread, sequential execution and
graph optimisation level ORT_ENABLE_ALL.

Streaming: the estimator keeps the features of the last T ticks (features.py explains held and filled
ranges and the prior), runs the network once per tick on that window and de-normalises its output. Before
T ticks have been seen the window is padded with copies of the first tick (a stationary history), and the
status says "warming up". Covariance: the validation residual second moment from the manifest, inflated by
documented heuristic factors (below) when inputs are filled, stale or held, or the window is not full.
"""
from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import onnxruntime as ort

from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.frontend import TickInputs
from hrc_localizer.learned.features import FeatureExtractor, unit_row
from hrc_localizer.learned.manifest import Manifest, find_model, verified_manifest

GRAPH_OPT_LEVEL = ort.GraphOptimizationLevel.ORT_ENABLE_ALL  # pinned (docs/facts.md)
PROVIDERS = ["CPUExecutionProvider"]
# Covariance inflation (heuristic, not fitted: the training runs have too few such ticks to fit it).
STALE_RANGE_S = 0.15          # a range older than 3 ticks at 20 Hz counts as stale (held)
STALE_RANGE_FACTOR = 1.0      # +1x the residual covariance per stale anchor at the current tick
FILLED_RANGE_FACTOR = 4.0     # +4x per anchor without any range within 0.5 s (value from the prior)
PRIOR_HELD_FACTOR = 3.0       # +3x when the SGL prior is held (Geo-LSTM only)


def make_session(path: str | Path) -> ort.InferenceSession:
    """An ONNX Runtime session with the pinned CPU configuration."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = GRAPH_OPT_LEVEL
    try:
        return ort.InferenceSession(str(path), sess_options=so, providers=PROVIDERS)
    except Exception as exc:  # ORT raises its own exception types for unreadable models
        raise InputError(f"ONNX Runtime cannot load the model ({type(exc).__name__}: {exc})", file=path) from None


class OnnxModel:
    """A verified model and its session. `predict_unit(ranges (B, T, N), prior (B, T, 3))` -> (B, 3)
    normalised positions; `prior` is ignored by the range-only LSTM."""

    def __init__(self, path: str | Path, manifest: Manifest) -> None:
        self.path = Path(path)
        self.manifest = manifest
        self.session = make_session(path)
        names = [i.name for i in self.session.get_inputs()]
        if names != list(manifest.inputs):
            raise InputError(f"model inputs {names} differ from the manifest's {list(manifest.inputs)}", file=path)
        self._output = self.session.get_outputs()[0].name

    @classmethod
    def load(cls, path: str | Path, cell: Cell, kind: str | None = None) -> "OnnxModel":
        """Load after verifying sha256, kind and cell (`InputError` on a mismatch)."""
        return cls(path, verified_manifest(path, cell, kind))

    def predict_unit(self, ranges: np.ndarray, prior: np.ndarray | None = None) -> np.ndarray:
        feeds = {"ranges": np.ascontiguousarray(ranges, dtype=np.float32)}
        if "prior" in self.manifest.inputs:
            feeds["prior"] = np.ascontiguousarray(prior, dtype=np.float32)
        return self.session.run([self._output], feeds)[0]


def resolve_model(cell: Cell, kind: str, model: str | Path | None = None) -> Path:
    """`model` when given, else the shipped model for this cell; `InputError` when there is none."""
    if model is not None:
        return Path(model)
    choice = find_model(cell, kind)
    if choice.path is None:
        raise InputError(f"no shipped {kind} model matches cell '{cell.name}' ({choice.why}): "
                         f"train one with `hrc-localizer train --cell CELL.toml --model {kind} --out MODEL.onnx` "
                         "and pass it with --model")
    return choice.path


class LearnedEstimator:
    """Streaming estimator over the last T ticks of one learned model (`method` = the model kind)."""

    def __init__(self, cell: Cell, model: str | Path | None = None, kind: str = "geo-lstm") -> None:
        self.method = kind
        self.model = OnnxModel.load(resolve_model(cell, kind, model), cell, kind)
        m = self.model.manifest
        self.T = m.window_t
        self.norm = m.normalization
        self.features = FeatureExtractor(cell, tuple(m.anchor_ids), self.norm)
        self.base_cov = np.array(m.residual_cov_m2, float)
        # the last T ticks' network inputs, normalised once when they arrive (`features.unit_row`)
        self._window: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=self.T)  # (ranges (N,), prior (3,))
        self._last_p: np.ndarray | None = None

    @property
    def sha256(self) -> str:
        return self.model.manifest.sha256

    def step(self, inputs: TickInputs) -> Estimate:
        f = self.features.step(inputs)
        self._window.append(unit_row(f, self.norm))
        if f.filled.all():
            return Estimate.lost(inputs.t_ns, self.method, "no UWB range from any anchor within 0.5 s", self._last_p)
        rows = list(self._window)
        k = len(rows)
        if k < self.T:
            rows = [rows[0]] * (self.T - k) + rows
        r = np.stack([ranges for ranges, _ in rows])
        p = np.stack([prior for _, prior in rows])
        y = self.model.predict_unit(r[None], p[None])[0]
        pos = self.norm.unit_to_pos(y)
        self._last_p = pos
        reasons, factor = [], 1.0
        if k < self.T:
            reasons.append(f"warming up ({k}/{self.T} ticks)")
            factor *= self.T / k
        filled = [a for a, x in zip(self.features.anchor_ids, f.filled) if x]
        stale = [a for a, x, age in zip(self.features.anchor_ids, f.filled, f.age_s) if not x and age > STALE_RANGE_S]
        if filled:
            reasons.append(f"no range within 0.5 s from {', '.join(filled)} (filled from the SGL prior)")
            factor += FILLED_RANGE_FACTOR * len(filled)
        if stale:
            reasons.append(f"held ranges from {', '.join(stale)}")
            factor += STALE_RANGE_FACTOR * len(stale)
        if self.method == "geo-lstm" and f.prior_held:
            reasons.append("SGL prior held (no SGL position)")
            factor += PRIOR_HELD_FACTOR
        status = Status.DEGRADED if reasons else Status.OK
        return Estimate(inputs.t_ns, pos, self.base_cov * factor, status, self.method, "; ".join(reasons))


class LstmEstimator(LearnedEstimator):
    """Range-only LSTM ([10]) through ONNX Runtime."""

    def __init__(self, cell: Cell, model: str | Path | None = None) -> None:
        super().__init__(cell, model, kind="lstm")


class GeoLstmEstimator(LearnedEstimator):
    """Geo-LSTM (paper Sec. III-C) through ONNX Runtime."""

    def __init__(self, cell: Cell, model: str | Path | None = None) -> None:
        super().__init__(cell, model, kind="geo-lstm")
