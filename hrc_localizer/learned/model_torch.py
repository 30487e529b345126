"""The range-only LSTM ([10]) and the Geo-LSTM (paper Sec. III-C, IV-A) in PyTorch: models, training, export.

Imports torch: only training, export and `bench` import this module; the runtime uses ONNX Runtime.

Both networks take normalised inputs (features.py) and output a normalised position in [0, 1]^3:
- `RangeLstm`: 2-layer LSTM (hidden 32) over the (T, N) ranges -> last hidden state -> FC -> ReLU.
- `GeoLstm`: eq. (8)-(17): a 2-layer LSTM over the ranges and one over the (T, 3) SGL prior, the two last
  hidden states concatenated (eq. 16), FC + ReLU (eq. 17).
The FC bias starts at 0.5 (errata 6, docs/errata.md): with PyTorch's default init the ReLU output can start (and stay)
at zero for the whole batch - a dead output that never receives a gradient.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from hrc_localizer.learned.dataset import Windows

HIDDEN = 32        # paper Sec. IV-A
LAYERS = 2         # paper Fig. 6: two 2-layer LSTMs
OUTPUT_BIAS_INIT = 0.5  # errata 6 (docs/errata.md): inside (0, 1) so the ReLU output starts alive
OPSET = 17         # docs/facts.md: exported with opset 17 through the TorchScript exporter (dynamo=False)
INPUT_RANGES, INPUT_PRIOR, OUTPUT = "ranges", "prior", "position"


def _init_output(fc: nn.Linear) -> None:
    nn.init.constant_(fc.bias, OUTPUT_BIAS_INIT)


class RangeLstm(nn.Module):
    """Range-only LSTM: (B, T, N) normalised ranges -> (B, 3) normalised position."""

    kind = "lstm"

    def __init__(self, n_anchors: int, hidden: int = HIDDEN, layers: int = LAYERS) -> None:
        super().__init__()
        self.ranges = nn.LSTM(n_anchors, hidden, layers, batch_first=True)
        self.fc = nn.Linear(hidden, 3)
        _init_output(self.fc)

    def forward(self, ranges: torch.Tensor) -> torch.Tensor:
        _, (h, _) = self.ranges(ranges)
        return torch.relu(self.fc(h[-1]))

    def inputs(self, w: Windows) -> tuple[torch.Tensor, ...]:
        return (torch.from_numpy(w.ranges),)


class GeoLstm(nn.Module):
    """Geo-LSTM: (B, T, N) normalised ranges and (B, T, 3) normalised SGL prior -> (B, 3) position."""

    kind = "geo-lstm"

    def __init__(self, n_anchors: int, hidden: int = HIDDEN, layers: int = LAYERS) -> None:
        super().__init__()
        self.ranges = nn.LSTM(n_anchors, hidden, layers, batch_first=True)   # eq. (8)
        self.prior = nn.LSTM(3, hidden, layers, batch_first=True)            # eq. (9)
        self.fc = nn.Linear(2 * hidden, 3)                                    # eq. (17)
        _init_output(self.fc)

    def forward(self, ranges: torch.Tensor, prior: torch.Tensor) -> torch.Tensor:
        _, (h_ran, _) = self.ranges(ranges)
        _, (h_pri, _) = self.prior(prior)
        h_all = torch.cat([h_ran[-1], h_pri[-1]], dim=1)                      # eq. (16)
        return torch.relu(self.fc(h_all))

    def inputs(self, w: Windows) -> tuple[torch.Tensor, ...]:
        return (torch.from_numpy(w.ranges), torch.from_numpy(w.prior))


MODELS: dict[str, type[nn.Module]] = {"lstm": RangeLstm, "geo-lstm": GeoLstm}


def input_names(kind: str) -> list[str]:
    return [INPUT_RANGES] if kind == "lstm" else [INPUT_RANGES, INPUT_PRIOR]


def build(kind: str, n_anchors: int, seed: int) -> nn.Module:
    """A freshly initialised model; the seed fixes the initial weights."""
    torch.manual_seed(seed)
    return MODELS[kind](n_anchors)


def configure_determinism(threads: int = 1) -> None:
    """Deterministic kernels and a fixed thread count (results then depend only on the seed)."""
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(threads)


@dataclass
class TrainParams:
    """Paper Sec. IV-A: Adam, batch 30, 100 epochs, MSE. `lr` is Adam's (and Keras') default."""

    epochs: int = 100
    batch: int = 30
    lr: float = 1e-3
    seed: int = 0
    threads: int = 1


@dataclass
class TrainResult:
    model: nn.Module
    train_loss: list[float] = field(default_factory=list)   # mean MSE per epoch (normalised units)
    val_loss: list[float] = field(default_factory=list)
    best_epoch: int = 0                                      # 1-based epoch whose weights are kept
    seconds: float = 0.0


def predict(model: nn.Module, w: Windows, batch: int = 4096) -> np.ndarray:
    """(W, 3) normalised predictions (inference mode, no gradients)."""
    model.eval()
    out = []
    with torch.inference_mode():
        xs = model.inputs(w)
        for i in range(0, len(w), batch):
            out.append(model(*(x[i:i + batch] for x in xs)).numpy())
    return np.concatenate(out) if out else np.zeros((0, 3), np.float32)


def train(kind: str, n_anchors: int, train_w: Windows, val_w: Windows, params: TrainParams = TrainParams(),
          progress: Callable | None = None, clock: Callable[[], float] | None = None) -> TrainResult:
    """Train with Adam on the window-weighted MSE (`Windows.weights()`: 1 for every window unless the data
    plan weights recordings against simulation); keep the weights of the epoch with the lowest validation
    loss (selection on the validation runs only - the test seeds are never seen). `progress(iterable, **kw)`
    is e.g. tqdm."""
    configure_determinism(params.threads)
    model = build(kind, n_anchors, params.seed)
    opt = torch.optim.Adam(model.parameters(), lr=params.lr)
    xs, y = model.inputs(train_w), torch.from_numpy(train_w.target)
    weight = torch.from_numpy(train_w.weights())
    val_y = val_w.target
    rng = np.random.default_rng(params.seed)  # shuffles windows of the training runs only
    result = TrainResult(model)
    best = (math.inf, None)
    start = clock() if clock else 0.0
    epochs = range(params.epochs)
    bar = progress(epochs, desc=f"train {kind}", unit="epoch") if progress else epochs
    for epoch in bar:
        model.train()
        order = torch.from_numpy(rng.permutation(len(train_w)))
        total = 0.0
        for i in range(0, len(order), params.batch):
            idx = order[i:i + params.batch]
            opt.zero_grad()
            w = weight[idx]
            per_window = torch.mean((model(*(x[idx] for x in xs)) - y[idx]) ** 2, dim=1)
            loss = torch.sum(w * per_window) / torch.sum(w)  # MSE, each window weighted (real vs simulated)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        result.train_loss.append(total / len(order))
        val = float(np.mean((predict(model, val_w) - val_y) ** 2))
        result.val_loss.append(val)
        if val < best[0]:
            best = (val, {k: v.clone() for k, v in model.state_dict().items()})
            result.best_epoch = epoch + 1
        if progress and hasattr(bar, "set_postfix"):
            bar.set_postfix(train=f"{result.train_loss[-1]:.2e}", val=f"{val:.2e}")
    if best[1] is not None:
        model.load_state_dict(best[1])
    model.eval()
    result.seconds = (clock() - start) if clock else 0.0
    return result


def export_onnx(model: nn.Module, n_anchors: int, T: int, path: str | Path) -> None:
    """Export with a dynamic batch axis (opset 17, TorchScript exporter, docs/facts.md)."""
    import warnings

    model.eval()
    kind = model.kind
    example = (torch.zeros(1, T, n_anchors),) + ((torch.zeros(1, T, 3),) if kind == "geo-lstm" else ())
    names = input_names(kind)
    axes = {n: {0: "batch"} for n in names + [OUTPUT]}
    with warnings.catch_warnings():
        # The legacy exporter is deprecated in favour of dynamo, and warns about LSTM batch sizes; the
        # parity test checks the exported graph against torch on batches of several sizes.
        warnings.simplefilter("ignore")
        torch.onnx.export(model, example, str(path), input_names=names, output_names=[OUTPUT],
                          dynamic_axes=axes, opset_version=OPSET, dynamo=False)
