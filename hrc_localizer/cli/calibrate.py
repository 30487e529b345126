"""`calibrate`: per-anchor range offsets and noise from a log with ground truth, into a new cell file."""
from __future__ import annotations

from pathlib import Path

from hrc_localizer.calibrate import calibrate
from hrc_localizer.cli._common import load_inputs, note

COMMAND = "calibrate"
HELP = "estimate per-anchor range offsets (with their sd) and LOS noise from a log with truth; write a new cell file"


def add_arguments(p) -> None:
    p.add_argument("log", help="sensor log with ground truth")
    p.add_argument("--cell", required=True, help="cell file to start from")
    p.add_argument("--out", required=True, help="calibrated cell file to write")


def run(args) -> int:
    cell, log = load_inputs(args.log, args.cell)
    cals = calibrate(log, cell)
    print(f"{'anchor':8s} {'offset_m':>9s} {'sd_m':>7s} {'noise_m':>8s} {'n':>6s} {'outliers':>9s}")
    for c in cals:
        print(f"{c.anchor_id:8s} {c.offset_m:+9.3f} {c.offset_sd_m:7.3f} {c.range_sd_m:8.3f} {c.n_ranges:6d} {100 * c.outlier_fraction:8.1f}%")
    calibrated = cell.with_offsets({c.anchor_id: (c.offset_m, c.offset_sd_m, c.range_sd_m) for c in cals})
    Path(args.out).write_text(f"# calibrated by hrc-localizer calibrate from {args.log}\n" + calibrated.to_toml(), encoding="utf-8")
    note(f"wrote {args.out}")
    return 0
