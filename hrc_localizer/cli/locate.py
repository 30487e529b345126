"""`locate`: run an estimator over a sensor log and write the estimate CSV."""
from __future__ import annotations

import re
from collections import Counter

from hrc_localizer.cli._common import load_inputs, note, output_path, within
from hrc_localizer.errors import InputError
from hrc_localizer.estimate import Status
from hrc_localizer.estimate_csv import write_estimates
from hrc_localizer.integrity import IntegrityMonitor
from hrc_localizer.pipeline import localize
from hrc_localizer.methods import METHODS, RECOMMENDED, resolve, build

COMMAND = "locate"
HELP = "run an estimator over a CSV sensor log (or MCAP recording) and write the estimate CSV"


def _methods_help() -> str:
    lines = [f"  {name:12s} {desc}" for name, desc in METHODS.items()]
    return "methods:\n" + "\n".join(lines)


MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 1000.0  # slower: the 150 ms hand-age budget is never met; faster: ticks
#                                       see no new data (the fastest sensor, the IMU, reports at 100-200 Hz)
LOST_WARN_FRACTION = 0.05               # more lost ticks than this get a warning (start-up loses one or two)

DESCRIPTION = HELP + "\n\n" + _methods_help() + f"""

After the estimator, the integrity checks the runtime runs (docs/integrity.md: the cell's volume, stuck
and impossible values, ranges against the estimate, a miswired anchor map, barometers against the IMU)
turn estimates the data cannot support into degraded or lost, with the reason in the `reason` column;
--no-integrity writes the estimator's own output.

Exit status: 0 when at least one tick has a position (a warning on stderr when more than
{100 * LOST_WARN_FRACTION:.0f} % are lost), 2 when none has (the estimate CSV is still written) or on bad input.
An MCAP recording is read with every chunk's CRC checked; where it is damaged or truncated, locate says on
stderr how far it read and uses what came before."""


def add_arguments(p) -> None:
    p.add_argument("log", help="sensor log (CSV, docs/formats.md section 2) or MCAP recording")
    p.add_argument("--cell", required=True, help="cell file (TOML)")
    p.add_argument("--method", default=RECOMMENDED, help="estimator (see the list above; default: recommended)")
    p.add_argument("--model", help="ONNX model for learned methods (default: the shipped model trained for this cell)")
    p.add_argument("--rate-hz", type=within(MIN_RATE_HZ, MAX_RATE_HZ), default=20.0,
                   help=f"localisation rate, {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} Hz (default 20)")
    p.add_argument("--no-integrity", action="store_true",
                   help="write the estimator's own statuses and covariances, without the integrity checks")
    p.add_argument("--out", required=True, help="estimate CSV to write")


def _kind(reason: str) -> str:
    """What an integrity reason is about, without its numbers: "ranges frozen", "barometer impossible"."""
    return re.split(r"[:(0-9-]", reason.split("integrity: ", 1)[1], maxsplit=1)[0].strip()


def run(args) -> int:
    out = output_path(args.out, "estimate CSV")
    cell, log = load_inputs(args.log, args.cell)
    spec = resolve(args.method, cell, args.model)
    estimator = build(spec, cell)
    note(f"method: {spec.description}")
    monitor = None if args.no_integrity else IntegrityMonitor(cell)
    estimates = localize(log.sensor_records(), cell, estimator, rate_hz=args.rate_hz, monitor=monitor)
    n = write_estimates(out, estimates)
    counts = Counter(str(e.status) for e in estimates)
    note(f"wrote {n} estimates to {out} ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})")
    flagged = Counter(_kind(e.reason) for e in estimates if "integrity: " in (e.reason or ""))
    for kind, k in flagged.most_common(3):
        note(f"integrity: {kind}: {k} ticks (the reason column says more)")
    lost = counts.get(Status.LOST.value, 0)
    if n and lost == n:
        raise InputError(f"no tick produced a position (all {n} lost): do the log's ranges belong to this cell's "
                         f"anchors, and are there at least 3 of them at a time?", file=args.log)
    if lost > LOST_WARN_FRACTION * n:
        note(f"warning: {lost} of {n} ticks ({100 * lost / n:.1f} %) are lost (no position)")
    return 0
