"""Train a learned model for a cell end to end: simulate -> features -> windows -> train -> ONNX + manifest.

Called by `hrc-localizer train`. Imports torch (through model_torch) only inside `train_model`, so the
command can report a missing training extra in one line.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.learned.dataset import (ARM_SCENARIOS, DRILL_SCENARIOS, RATE_HZ, TRAIN_SEEDS, VAL_SEEDS,
                                           RunFeatures, make_windows, run_features)
from hrc_localizer.learned.features import WINDOW_T, Normalization
from hrc_localizer.learned.manifest import Manifest, cell_signature, manifest_path, sha256_file

TORCH_MISSING = "PyTorch is not installed: install the training extra: pip install -e '.[train]'"


@dataclass(frozen=True)
class DataPlan:
    """Which simulated runs train and validate a model. Split by scenario and seed (never by window)."""

    scenarios: tuple[str, ...] = DRILL_SCENARIOS + ARM_SCENARIOS
    train_seeds: tuple[int, ...] = TRAIN_SEEDS
    val_seeds: tuple[int, ...] = VAL_SEEDS
    logs: tuple[str, ...] = ()          # recordings with truth: added to the training runs
    stride: int = 1                     # keep every stride-th training window (dataset size vs time)


@dataclass
class Dataset:
    norm: Normalization
    anchor_ids: tuple[str, ...]
    train_runs: list[RunFeatures]
    val_runs: list[RunFeatures]
    plan: DataPlan
    seconds: float = 0.0


def cell_spec(cell: Cell):
    """The simulator's `CellSpec` for a localiser `Cell` (anchor positions, base barometer, robot pose)."""
    from hrc_localizer.scenario_bridge import to_cell_spec
    return to_cell_spec(cell)


def simulate_run(spec, scenario: str, seed: int) -> tuple[list, dict[str, tuple[float, float, float]] | None]:
    """(time-ordered records with truth, calibrated offsets) of one simulated run. The offsets are what
    `simulate` writes into the run's cell file - (offset_m, offset_sd_m, range_sd_m) per anchor - so the
    network sees ranges corrected exactly as `locate` corrects them with that cell file."""
    import scenarios
    run = scenarios.simulate(scenario, seed, cell=spec)
    offsets = {a: (float(o), float(run.calibration_sd_m), float(run.range_sd_m))
               for a, o in run.calibrated_offsets_m.items()}
    return list(run.records), offsets


def simulator_fingerprint() -> str:
    """sha256 over the simulator's code and data files (scenarios/*.py, scenarios/data/*): tells whether a
    shipped model was trained on the simulator as it is now."""
    import hashlib

    import scenarios
    root = Path(scenarios.__file__).parent
    h = hashlib.sha256()
    for f in sorted([*root.glob("*.py"), *(root / "data").glob("*")]):
        if f.is_file():
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def build_dataset(cell: Cell, plan: DataPlan = DataPlan(), progress: Callable | None = None,
                  simulate: Callable = simulate_run, clock: Callable[[], float] | None = None) -> Dataset:
    """Simulate every (scenario, seed) of the plan for `cell` and extract features; read the logs.
    `simulate(spec, scenario, seed)` returns (records, offsets or None); each simulated run is
    featurised with the cell carrying that run's calibrated range offsets, the logs with `cell` itself.
    `clock` (seconds), when given, times the build for the manifest (the caller owns the clock)."""
    from hrc_localizer.sensor_log import read_sensor_log
    start = clock() if clock else 0.0
    spec = cell_spec(cell)
    lo, hi = spec.room_box()
    norm = Normalization.for_room(lo, hi, cell.positions_m())
    ids = cell.anchor_ids
    jobs = [(s, seed, "train") for seed in plan.train_seeds for s in plan.scenarios]
    jobs += [(s, seed, "val") for seed in plan.val_seeds for s in plan.scenarios]
    it = progress(jobs, desc="simulate", unit="run") if progress else jobs
    train, val = [], []
    for scenario, seed, part in it:
        records, offsets = simulate(spec, scenario, seed)
        run_cell = cell.with_offsets(offsets) if offsets else cell
        rf = run_features(f"{scenario}/seed{seed}", records, run_cell, ids, norm)
        (train if part == "train" else val).append(rf)
    for path in plan.logs:
        log = read_sensor_log(path, cell)
        if len(log.truth()[0]) == 0:
            from hrc_localizer.errors import InputError
            raise InputError("a training log needs ground truth columns (true_x_m, true_y_m, true_z_m)", file=path)
        train.append(run_features(f"log:{Path(path).name}", list(log.records), cell, ids, norm))
    return Dataset(norm, ids, train, val, plan, (clock() - start) if clock else 0.0)


def rmse_3d(pred_m: np.ndarray, truth_m: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((pred_m - truth_m) ** 2, axis=1))))


@dataclass
class Trained:
    onnx_path: Path
    manifest: Manifest
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    plot_path: Path | None = None
    plot_message: str = ""


def train_model(cell: Cell, data: Dataset, kind: str, out: str | Path, epochs: int = 100, seed: int = 0,
                threads: int = 1, progress: Callable | None = None, clock: Callable[[], float] | None = None) -> Trained:
    """Train `kind` on `data`, export `out` (.onnx), write its manifest (.json) and loss curve (.loss.png).
    `clock` (seconds), when given, times the training for the manifest."""
    from hrc_localizer.learned import model_torch as mt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    train_w = make_windows(data.train_runs, data.norm, WINDOW_T, data.plan.stride)
    val_w = make_windows(data.val_runs, data.norm, WINDOW_T)
    params = mt.TrainParams(epochs=epochs, seed=seed, threads=threads)
    res = mt.train(kind, len(data.anchor_ids), train_w, val_w, params, progress=progress, clock=clock)
    mt.export_onnx(res.model, len(data.anchor_ids), WINDOW_T, out)

    pred_m = data.norm.unit_to_pos(mt.predict(res.model, val_w))
    truth_m = data.norm.unit_to_pos(val_w.target)
    err = pred_m - truth_m
    prior_m = data.norm.unit_to_pos(val_w.prior[:, -1])
    per_run = {}
    for k, run in enumerate(data.val_runs):
        sel = val_w.run == k
        if sel.any():
            per_run[run.name] = round(rmse_3d(pred_m[sel], truth_m[sel]), 4)
    metrics = {
        "val_rmse_3d_m": rmse_3d(pred_m, truth_m),
        "val_rmse_axis_m": [float(v) for v in np.sqrt(np.mean(err ** 2, axis=0))],
        "val_sgl_prior_rmse_3d_m": rmse_3d(prior_m, truth_m),
        "val_rmse_3d_per_run_m": per_run,
        "val_windows": int(len(val_w)),
        "train_windows": int(len(train_w)),
        "best_epoch": res.best_epoch,
        "final_train_mse": res.train_loss[-1],
        "final_val_mse": res.val_loss[-1],
    }
    names = mt.input_names(kind)
    n = len(data.anchor_ids)
    shapes = {"ranges": ["batch", WINDOW_T, n], "prior": ["batch", WINDOW_T, 3]}
    manifest = Manifest(
        kind=kind, onnx_file=out.name, sha256=sha256_file(out),
        inputs={k: shapes[k] for k in names}, outputs={mt.OUTPUT: ["batch", 3]},
        window_t=WINDOW_T, anchor_ids=list(data.anchor_ids), normalization=data.norm,
        cell=cell_signature(cell),
        residual_cov_m2=(err.T @ err / len(err)).tolist(),
        training={
            "scenarios": list(data.plan.scenarios), "simulator_sha256": _fingerprint_or_none(),
            "train_seeds": list(data.plan.train_seeds),
            "val_seeds": list(data.plan.val_seeds), "logs": [Path(p).name for p in data.plan.logs],
            "window_stride": data.plan.stride, "rate_hz": RATE_HZ,
            "epochs": epochs, "batch": params.batch, "optimizer": "Adam", "lr": params.lr, "loss": "MSE",
            "hidden": mt.HIDDEN, "layers": mt.LAYERS, "output_bias_init": mt.OUTPUT_BIAS_INIT,
            "seed": seed, "threads": threads, "weights": "epoch with the lowest validation MSE",
            "train_seconds": round(res.seconds, 1), "dataset_seconds": round(data.seconds, 1),
            "torch": _torch_version(), "opset": mt.OPSET,
            "missing_ranges": "held within 0.5 s, else filled with the SGL prior's predicted range",
        },
        metrics=metrics,
    )
    manifest_path(out).write_text(manifest.to_json(), encoding="utf-8")
    plot, msg = plot_loss(res.train_loss, res.val_loss, out.with_suffix(".loss.png"), f"{kind} ({cell.name})")
    return Trained(out, manifest, res.train_loss, res.val_loss, plot, msg)


def _fingerprint_or_none() -> str | None:
    try:
        return simulator_fingerprint()
    except ImportError:
        return None


def _torch_version() -> str:
    import torch
    return torch.__version__


def plot_loss(train_loss: Sequence[float], val_loss: Sequence[float], path: Path, title: str):
    """Loss-curve PNG; (None, message) when matplotlib is missing."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None, "matplotlib not installed: loss curve not plotted (pip install -e '.[plots]')"
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ep = np.arange(1, len(train_loss) + 1)
    ax.semilogy(ep, train_loss, label="train")
    ax.semilogy(ep, val_loss, label="validation")
    ax.set_xlabel("epoch"); ax.set_ylabel("MSE (normalised units)"); ax.set_title(title)
    ax.legend(); ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout(); fig.savefig(path); plt.close(fig)
    return path, f"loss curve: {path}"
