"""Add the training description the recommended estimator's guard needs (`training_support`,
`input_ranges`) to the manifest of a model trained before manifests recorded it, from the same training
data its manifest names (scenarios, seeds, recordings), re-simulated and re-featurised exactly as training
did. The model file and its sha256 are untouched; the manifest says the description was added afterwards.

    python -m hrc_localizer.learned.describe MODEL.onnx --cell CELL.toml
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.learned import training as tr
from hrc_localizer.learned.manifest import manifest_path, verified_manifest


def describe(onnx_path: str | Path, cell: Cell) -> dict:
    """Recompute and write `training_support` and `input_ranges` into the model's manifest; returns them."""
    m = verified_manifest(onnx_path, cell)
    t = m.training
    logs = tuple(d["path"] if isinstance(d, dict) else d for d in t.get("logs", []))
    plan = tr.DataPlan(scenarios=tuple(t["scenarios"]), train_seeds=tuple(t["train_seeds"]),
                       val_seeds=(), logs=logs, replay_seeds=tuple(t.get("replay_seeds", ())),
                       real_share=t.get("real_share", tr.REAL_SHARE), stride=t.get("window_stride", 1))
    data = tr.build_dataset(cell, plan)
    w = tr.training_windows(data)
    if len(w) != m.metrics.get("train_windows", len(w)):
        raise InputError(f"the re-built training data has {len(w)} windows, the manifest {m.metrics['train_windows']}: "
                         "the simulator or the features changed since training; retrain instead", file=onnx_path)
    m.training_support = tr.training_support(w, data.norm)
    m.input_ranges = tr.input_ranges(w)
    m.training["description_added"] = "training_support and input_ranges computed afterwards from the same runs"
    manifest_path(onnx_path).write_text(m.to_json(), encoding="utf-8")
    return {"training_support": m.training_support, "input_ranges": m.input_ranges}


def main(argv: list[str] | None = None) -> int:
    from hrc_localizer.cell import load_cell
    p = argparse.ArgumentParser(prog="python -m hrc_localizer.learned.describe", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", help="the .onnx model (its manifest is beside it)")
    p.add_argument("--cell", required=True, help="the cell file the model was trained for")
    args = p.parse_args(argv)
    try:
        d = describe(args.model, load_cell(args.cell))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.model}: {len(d['training_support']['counts'])} occupied voxels, input ranges recorded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
