"""`simulate`: write a simulated sensor log (with truth) and the cell file it was simulated for.

The cell file written next to the log carries the per-anchor range offsets a calibration of the
simulated hardware found (true offsets plus a small residual), so `locate LOG --cell DIR/cell.toml`
sees calibrated ranges, while the packaged uncalibrated paper cell lets `calibrate` find them.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from hrc_localizer.cell import load_cell
from hrc_localizer.cli._common import note
from hrc_localizer.errors import InputError
from hrc_localizer.scenario_bridge import to_cell_spec
from hrc_localizer.sensor_log import write_sensor_log

COMMAND = "simulate"
HELP = "simulate a scenario of a cell and write DIR/log.csv (sensor log with truth) and DIR/cell.toml"


def _scenarios():
    import scenarios  # the simulator is a sibling package; imported here so other commands stay light
    return scenarios


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", help="scenario name (see --list)")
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
    if not args.scenario:
        raise InputError("--scenario NAME is required (or --list)")
    if not args.out:
        raise InputError("--out DIR is required")
    if args.scenario not in sc.list_scenarios():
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
    note(f"{args.scenario} seed {args.seed}: {result.metadata['duration_s']:.0f} s, {len(result.records)} records "
         f"-> {out / 'log.csv'}, {out / 'cell.toml'} (NLOS: {nlos})")
    return 0
