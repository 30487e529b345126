"""`simulate`: write a simulated sensor log (with truth) and the cell file it was simulated for.

The cell file written next to the log carries the per-anchor range offsets a calibration of the
simulated hardware found (true offsets plus a small residual), so `locate LOG --cell DIR/cell.toml`
sees calibrated ranges, while the packaged uncalibrated paper cell lets `calibrate` find them.

`--trajectory LOG.csv` replays a recorded truth path (the `true_x_m, true_y_m, true_z_m` columns of a
sensor log, e.g. the user's own recording) in the cell instead of a named scenario, so that simulated
data cover where the tag really goes (`scenarios.replay`).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hrc_localizer.cell import load_cell
from hrc_localizer.cli._common import note
from hrc_localizer.errors import InputError
from hrc_localizer.scenario_bridge import to_cell_spec
from hrc_localizer.sensor_log import write_sensor_log

MIN_TRAJECTORY_SAMPLES = 4  # a cubic spline through fewer is not a path

COMMAND = "simulate"
HELP = ("simulate a scenario (or replay a recorded truth path) in a cell and write DIR/log.csv (sensor log with "
        "truth) and DIR/cell.toml")


def _scenarios():
    import scenarios  # the simulator is a sibling package; imported here so other commands stay light
    return scenarios


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", help="scenario name (see --list)")
    p.add_argument("--trajectory", metavar="LOG.csv",
                   help="replay the truth path (true_x_m, true_y_m, true_z_m) of this CSV log instead of a scenario")
    p.add_argument("--seed", type=int, default=0, help="random seed (non-negative; default 0)")
    p.add_argument("--cell", help="cell file (TOML) to simulate (default: the paper's cell)")
    p.add_argument("--out", help="output directory (created if missing)")
    p.add_argument("--round-robin", action="store_true",
                   help="UWB reports one anchor per frame, cycling (default: all anchors at 20 Hz, as in the paper)")
    p.add_argument("--duration", type=float, help="run length in seconds (default: the scenario's)")
    p.add_argument("--list", action="store_true", help="list the scenarios and exit")


def run(args) -> int:
    sc = _scenarios()
    if args.list:
        for name in sc.list_scenarios():
            print(name)
        return 0
    if bool(args.scenario) == bool(args.trajectory):
        raise InputError("give either --scenario NAME or --trajectory LOG.csv (or --list)")
    if not args.out:
        raise InputError("--out DIR is required")
    if args.scenario and args.scenario not in sc.list_scenarios():
        raise InputError(f"unknown scenario {args.scenario!r} (known: {', '.join(sc.list_scenarios())})")
    if args.seed < 0:
        raise InputError(f"--seed must be non-negative, got {args.seed}")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration must be positive, got {args.duration}")
    cell = load_cell(args.cell or sc.default_cell_path())
    try:
        spec = to_cell_spec(cell)
    except ValueError as exc:
        raise InputError(str(exc), file=args.cell) from None
    overrides = {}
    if args.round_robin:
        overrides["uwb__mode"] = "round_robin"
    if args.trajectory:
        t_s, p_m = _truth_path(args.trajectory, args.duration)
        result = sc.replay(t_s, p_m, args.seed, spec, **overrides)
    else:
        if args.duration is not None:
            overrides["duration_s"] = float(args.duration)
        result = sc.simulate(args.scenario, args.seed, spec, **overrides)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    calibrated = cell.with_offsets({a: (off, result.calibration_sd_m, result.range_sd_m)
                                    for a, off in result.calibrated_offsets_m.items()})
    write_sensor_log(out / "log.csv", result.records, anchor_ids=spec.anchor_ids, comments=result.comments())
    (out / "cell.toml").write_text(calibrated.to_toml(), encoding="utf-8")
    nlos = ", ".join(f"{a} {v:.0%}" for a, v in result.ranges.nlos_fraction().items())
    note(f"{args.scenario or 'replay of ' + args.trajectory} seed {args.seed}: {result.metadata['duration_s']:.0f} s, {len(result.records)} records "
         f"-> {out / 'log.csv'}, {out / 'cell.toml'} (NLOS: {nlos})")
    return 0


def _truth_path(path: str, duration_s: float | None):
    """(t_s, p_m) of the truth columns of a CSV sensor log, cut to `duration_s`; `InputError` without truth."""
    from hrc_localizer.sensor_log import read_sensor_log
    if Path(path).is_dir():
        raise InputError("is a directory, not a CSV sensor log", file=path)
    t_ns, p_m = read_sensor_log(path, require_ranges=False).truth()
    if len(t_ns) < MIN_TRAJECTORY_SAMPLES:
        raise InputError(f"needs at least {MIN_TRAJECTORY_SAMPLES} truth samples (true_x_m, true_y_m, true_z_m), "
                         f"found {len(t_ns)}", file=path)
    keep = np.concatenate([[True], np.diff(t_ns) > 0])  # repeated timestamps: the first sample
    t_s, p_m = (t_ns[keep] - t_ns[0]) * 1e-9, p_m[keep]
    if duration_s is not None:
        t_s, p_m = t_s[t_s <= duration_s], p_m[t_s <= duration_s]
    return t_s, p_m
