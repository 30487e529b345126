"""Train a learned model for a cell end to end: data -> features -> windows -> train -> ONNX + manifest.

The data (`DataPlan`):
- simulated runs of the cell's scenarios, split by seed (`train_seeds` / `val_seeds`);
- random hand paths through the whole room with random extra obstacles (`RANDOM_PATHS`, learned/paths.py),
  replayed in the cell: the scenarios alone keep the hand in a few places, and a network trained on them
  learns those places instead of the sensors;
- recordings with truth (`logs`), each checked against the cell first (a CSV log carries no anchor
  positions: `check_log_against_cell`), and simulated replays of their truth paths (`replay_seeds`), so
  that simulation covers where the tag really goes;
- validation from held-out recordings when there are any, split by recording or by time, never by window
  (`val_logs`; else the last of several logs; else the last `VAL_TIME_FRACTION` of a single log), which
  then also selects the best epoch and gives the model's covariance; else the simulated validation runs;
- weights: mixed with simulation, the real windows carry `real_share` of the training loss (a few minutes
  of recording would otherwise be a few per cent of the windows).

Called by `hrc-localizer train`. Imports torch (through model_torch) only inside `train_model`, so the
command can report a missing training extra in one line.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from hrc_localizer.calibrate import robust_location
from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.learned.dataset import (ARM_SCENARIOS, DRILL_SCENARIOS, RATE_HZ, TRAIN_SEEDS, VAL_SEEDS,
                                           RunFeatures, Windows, make_windows, run_features, split_by_time)
from hrc_localizer.learned.features import WINDOW_T, Normalization
from hrc_localizer.learned.manifest import Manifest, cell_signature, manifest_path, sha256_file

TORCH_MISSING = "PyTorch is not installed: install the training extra: pip install -e '.[train]'"
RANDOM_PATHS = "random-paths"     # the pseudo-scenario of random hand paths (learned/paths.py)
RANDOM_PATH_S = 120.0             # length of one random-path run
REAL_SHARE = 0.5                  # share of the training loss from recordings when mixed with simulation
VAL_TIME_FRACTION = 0.25          # a single recording validates on its last quarter (by time)
LOG_MAX_OFFSET_M = 1.0            # a log whose ranges sit further (median) from the cell's anchors ...
LOG_MAX_SPREAD_M = 0.5            # ... or scatter more (robust sd) was recorded with another layout
LOG_MIN_RANGES = 30               # anchors with fewer ranges (with truth) are not checked
SUPPORT_VOXEL_M = 0.25            # training support: where the training windows put the tag, per voxel


@dataclass(frozen=True)
class DataPlan:
    """Which runs train and validate a model. Split by scenario and seed, recording or time (never by
    window)."""

    scenarios: tuple[str, ...] = DRILL_SCENARIOS + ARM_SCENARIOS + (RANDOM_PATHS,)
    train_seeds: tuple[int, ...] = TRAIN_SEEDS
    val_seeds: tuple[int, ...] = VAL_SEEDS
    logs: tuple[str, ...] = ()          # recordings with truth
    val_logs: tuple[str, ...] = ()      # recordings held out for validation (default: see module docstring)
    replay_seeds: tuple[int, ...] = ()  # simulated replays of each training log's truth path
    real_share: float = REAL_SHARE
    stride: int = 1                     # keep every stride-th training window (dataset size vs time)


@dataclass
class Dataset:
    norm: Normalization
    anchor_ids: tuple[str, ...]
    train_runs: list[RunFeatures]
    val_runs: list[RunFeatures]
    plan: DataPlan
    seconds: float = 0.0
    real_train: list[bool] = field(default_factory=list)   # per training run: from a recording
    real_val: list[bool] = field(default_factory=list)     # per validation run: from a recording
    logs: list[dict] = field(default_factory=list)         # path, sha256, role of every recording used


def cell_spec(cell: Cell):
    """The simulator's `CellSpec` for a localiser `Cell` (anchor positions, base barometer, robot pose)."""
    from hrc_localizer.scenario_bridge import to_cell_spec
    return to_cell_spec(cell)


def _offsets(run) -> dict[str, tuple[float, float, float]]:
    """What `simulate` writes into the run's cell file - (offset_m, offset_sd_m, range_sd_m) per anchor -
    so the network sees ranges corrected exactly as `locate` corrects them with that cell file."""
    return {a: (float(o), float(run.calibration_sd_m), float(run.range_sd_m)) for a, o in run.calibrated_offsets_m.items()}


def simulate_run(spec, scenario: str, seed: int) -> tuple[list, dict[str, tuple[float, float, float]] | None]:
    """(time-ordered records with truth, calibrated offsets) of one simulated run: a scenario, or a random
    path with random obstacles (`RANDOM_PATHS`) replayed in the cell."""
    import scenarios
    if scenario == RANDOM_PATHS:
        from hrc_localizer.learned.paths import random_boxes, random_path
        lo, hi = spec.room_box()
        t, p = random_path(seed, lo, hi, RANDOM_PATH_S)
        run = scenarios.replay(t, p, seed, spec, name=f"{RANDOM_PATHS}-{seed}", boxes=random_boxes(seed, lo, hi))
    else:
        run = scenarios.simulate(scenario, seed, cell=spec)
    return list(run.records), _offsets(run)


def replay_log(spec, t_ns: np.ndarray, p_m: np.ndarray, seed: int, name: str):
    """(records, offsets) of a simulated replay of a recording's truth path."""
    import scenarios
    keep = np.concatenate([[True], np.diff(t_ns) > 0])
    run = scenarios.replay(t_ns[keep] * 1e-9, p_m[keep], seed, spec, name=name)
    return list(run.records), _offsets(run)


def check_log_against_cell(log, cell: Cell) -> None:
    """`InputError` when a recording's ranges do not fit the cell's anchor positions given its truth: for
    every anchor with enough ranges, the residual range - |truth - anchor| must have a median within
    `LOG_MAX_OFFSET_M` (a range offset) and a robust sd within `LOG_MAX_SPREAD_M`. A log recorded with
    another anchor layout fails by metres."""
    from firmware_io.records import RangeFrame
    from hrc_localizer.evaluate import interpolate_truth
    tt, tp = log.truth()
    if len(tt) < 2:
        raise InputError("a training log needs ground truth columns (true_x_m, true_y_m, true_z_m)", file=log.path)
    frames = [r for r in log.records if isinstance(r, RangeFrame)]
    for a in cell.anchors:
        t = np.array([f.t_ns for f in frames if a.id in f.ranges_m], np.int64)
        r = np.array([f.ranges_m[a.id] for f in frames if a.id in f.ranges_m], float)
        p, ok = interpolate_truth(t, tt, tp)
        if ok.sum() < LOG_MIN_RANGES:
            continue
        res = r[ok] - np.linalg.norm(p[ok] - np.asarray(a.position_m), axis=1)
        offset, spread, _ = robust_location(res)
        if abs(offset) > LOG_MAX_OFFSET_M or spread > LOG_MAX_SPREAD_M:
            raise InputError(f"does not fit cell '{cell.name}': the ranges of anchor {a.id} differ from the "
                             f"distances to its position by {offset:+.2f} m (median, robust sd {spread:.2f} m; "
                             f"at most {LOG_MAX_OFFSET_M} / {LOG_MAX_SPREAD_M} m): recorded with another anchor "
                             "layout, or the wrong cell file", file=log.path)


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


def read_training_logs(cell: Cell, plan: DataPlan) -> list:
    """Every log of the plan, parsed and checked against the cell (before any simulation runs)."""
    from hrc_localizer.sensor_log import read_sensor_log
    logs = []
    for path in dict.fromkeys(plan.logs + plan.val_logs):
        if Path(path).is_dir():
            raise InputError("is a directory, not a CSV sensor log", file=path)
        log = read_sensor_log(path, cell)
        check_log_against_cell(log, cell)
        logs.append(log)
    return logs


def build_dataset(cell: Cell, plan: DataPlan = DataPlan(), progress: Callable | None = None,
                  simulate: Callable = simulate_run, clock: Callable[[], float] | None = None) -> Dataset:
    """Read and check the logs, simulate every (scenario, seed) of the plan for `cell`, extract features
    and split (module docstring). `simulate(spec, scenario, seed)` returns (records, offsets or None);
    each simulated run is featurised with the cell carrying that run's calibrated range offsets, the logs
    with `cell` itself. `clock` (seconds), when given, times the build for the manifest."""
    start = clock() if clock else 0.0
    logs = read_training_logs(cell, plan)
    spec = cell_spec(cell)
    lo, hi = spec.room_box()
    norm = Normalization.for_room(lo, hi, cell.positions_m())
    ids = cell.anchor_ids
    data = Dataset(norm, ids, [], [], plan)

    def add(rf: RunFeatures, part: str, real: bool) -> None:
        (data.train_runs if part == "train" else data.val_runs).append(rf)
        (data.real_train if part == "train" else data.real_val).append(real)

    # recordings: split by recording, or by time for a single one
    explicit = {str(Path(v)) for v in plan.val_logs}
    train_logs = [str(Path(v)) for v in plan.logs if str(Path(v)) not in explicit]
    val_paths = explicit or ({train_logs[-1]} if len(train_logs) > 1 else set())
    replay_paths: list[tuple[object, int | None]] = []   # (log, last tick ns of its training part or None)
    for log in logs:
        rf = run_features(f"log:{Path(log.path).name}", list(log.records), cell, ids, norm)
        if log.path in val_paths:
            add(rf, "val", True)
            role = "validation"
        elif not val_paths:
            try:
                before, after = split_by_time(rf, VAL_TIME_FRACTION)
            except ValueError as exc:
                raise InputError(f"cannot hold out its last {VAL_TIME_FRACTION:.0%} for validation: {exc}",
                                 file=log.path) from None
            add(before, "train", True)
            add(after, "val", True)
            role = f"train (first {1 - VAL_TIME_FRACTION:.0%} by time) + validation (last {VAL_TIME_FRACTION:.0%})"
            replay_paths.append((log, int(before.t_ns[-1])))
        else:
            add(rf, "train", True)
            role = "train"
            replay_paths.append((log, None))
        data.logs.append({"path": str(Path(log.path).resolve()), "sha256": sha256_file(log.path), "role": role})

    jobs = [(s, seed, "train") for seed in plan.train_seeds for s in plan.scenarios]
    jobs += [(s, seed, "val") for seed in plan.val_seeds for s in plan.scenarios]
    replays = [(log, until, seed) for log, until in replay_paths for seed in plan.replay_seeds]
    it = progress(jobs + replays, desc="simulate", unit="run") if progress else jobs + replays
    for job in it:
        if not isinstance(job[0], str):
            log, until, seed = job
            tt, tp = log.truth()
            keep = tt <= until if until is not None else np.ones(len(tt), bool)  # never the validation part
            records, offsets = replay_log(spec, tt[keep], tp[keep], seed, f"replay:{Path(log.path).name}")
            name, part = f"replay:{Path(log.path).name}/seed{seed}", "train"
        else:
            scenario, seed, part = job
            records, offsets = simulate(spec, scenario, seed)
            name = f"{scenario}/seed{seed}"
        run_cell = cell.with_offsets(offsets) if offsets else cell
        add(run_features(name, records, run_cell, ids, norm), part, False)
    data.seconds = (clock() - start) if clock else 0.0
    return data


def training_windows(data: Dataset) -> Windows:
    """The training windows with their weights: recordings carry `real_share` of the loss when mixed."""
    w = make_windows(data.train_runs, data.norm, WINDOW_T, data.plan.stride)
    real = np.asarray(data.real_train, bool)[w.run]
    n_real, n_sim = int(real.sum()), int((~real).sum())
    w_real = data.plan.real_share / (1.0 - data.plan.real_share) * n_sim / n_real if n_real and n_sim else 1.0
    return replace(w, weight=np.where(real, w_real, 1.0).astype(np.float32))


def validation_runs(data: Dataset) -> tuple[list[RunFeatures], str]:
    """The runs that select the epoch and give the covariance: the held-out recordings when there are
    any, else the simulated validation runs; and which it is."""
    real = [r for r, is_real in zip(data.val_runs, data.real_val) if is_real]
    return (real, "held-out recordings") if real else (data.val_runs, "simulated validation runs")


def training_support(w: Windows, norm: Normalization) -> dict:
    """Voxel counts of the training windows' target positions (the manifest's `training_support`)."""
    pos = norm.unit_to_pos(w.target)
    origin = norm.lo
    idx = np.floor((pos - origin) / SUPPORT_VOXEL_M).astype(int)
    keys, counts = np.unique(idx, axis=0, return_counts=True)
    return {"voxel_m": SUPPORT_VOXEL_M, "origin_m": [float(v) for v in origin],
            "counts": {f"{k[0]},{k[1]},{k[2]}": int(c) for k, c in zip(keys, counts)}}


def input_ranges(w: Windows) -> dict:
    """Per model anchor, the training range of the normalised range input (the manifest's `input_ranges`)."""
    r = w.ranges.reshape(-1, w.ranges.shape[-1])
    return {"ranges_unit_min": [float(v) for v in r.min(axis=0)], "ranges_unit_max": [float(v) for v in r.max(axis=0)]}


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

    if not data.train_runs:
        raise InputError("nothing to train on: no scenarios and no --log recordings")
    if not data.val_runs:
        raise InputError("nothing to validate on: give validation seeds, several --log recordings or a longer one")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    train_w = training_windows(data)
    val_runs, val_source = validation_runs(data)
    val_w = make_windows(val_runs, data.norm, WINDOW_T)
    params = mt.TrainParams(epochs=epochs, seed=seed, threads=threads)
    res = mt.train(kind, len(data.anchor_ids), train_w, val_w, params, progress=progress, clock=clock)
    mt.export_onnx(res.model, len(data.anchor_ids), WINDOW_T, out)

    pred_m = data.norm.unit_to_pos(mt.predict(res.model, val_w))
    truth_m = data.norm.unit_to_pos(val_w.target)
    err = pred_m - truth_m
    prior_m = data.norm.unit_to_pos(val_w.prior[:, -1])
    per_run = {}
    for k, run in enumerate(val_runs):
        sel = val_w.run == k
        if sel.any():
            per_run[run.name] = round(rmse_3d(pred_m[sel], truth_m[sel]), 4)
    metrics = {
        "val_rmse_3d_m": rmse_3d(pred_m, truth_m),
        "val_rmse_axis_m": [float(v) for v in np.sqrt(np.mean(err ** 2, axis=0))],
        "val_sgl_prior_rmse_3d_m": rmse_3d(prior_m, truth_m),
        "val_rmse_3d_per_run_m": per_run,
        "val_windows": int(len(val_w)),
        "validation_source": val_source,
        "train_windows": int(len(train_w)),
        "train_windows_from_recordings": int(np.asarray(data.real_train, bool)[train_w.run].sum()),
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
            "val_seeds": list(data.plan.val_seeds), "logs": data.logs,
            "replay_seeds": list(data.plan.replay_seeds), "real_share": data.plan.real_share,
            "window_stride": data.plan.stride, "rate_hz": RATE_HZ,
            "epochs": epochs, "batch": params.batch, "optimizer": "Adam", "lr": params.lr, "loss": "MSE",
            "hidden": mt.HIDDEN, "layers": mt.LAYERS, "output_bias_init": mt.OUTPUT_BIAS_INIT,
            "seed": seed, "threads": threads, "weights": "epoch with the lowest validation MSE",
            "train_seconds": round(res.seconds, 1), "dataset_seconds": round(data.seconds, 1),
            "torch": _torch_version(), "opset": mt.OPSET,
            "missing_ranges": "held within 0.5 s, else filled with the SGL prior's predicted range",
        },
        metrics=metrics,
        training_support=training_support(train_w, data.norm),
        input_ranges=input_ranges(train_w),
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
