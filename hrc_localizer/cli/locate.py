"""`locate`: run an estimator over a sensor log and write the estimate CSV."""
from __future__ import annotations

from collections import Counter

from hrc_localizer.cli._common import load_inputs, note, positive
from hrc_localizer.estimate_csv import write_estimates
from hrc_localizer.pipeline import localize
from hrc_localizer.methods import METHODS, RECOMMENDED, resolve, build

COMMAND = "locate"
HELP = "run an estimator over a CSV sensor log (or MCAP recording) and write the estimate CSV"


def _methods_help() -> str:
    lines = [f"  {name:12s} {desc}" for name, desc in METHODS.items()]
    return "methods:\n" + "\n".join(lines)


DESCRIPTION = HELP + "\n\n" + _methods_help()


def add_arguments(p) -> None:
    p.add_argument("log", help="sensor log (CSV, INTERFACES.md section 2) or MCAP recording")
    p.add_argument("--cell", required=True, help="cell file (TOML)")
    p.add_argument("--method", default=RECOMMENDED, help="estimator (see the list above; default: recommended)")
    p.add_argument("--model", help="ONNX model for learned methods (default: the shipped model trained for this cell)")
    p.add_argument("--rate-hz", type=positive, default=20.0, help="localisation rate (default 20)")
    p.add_argument("--out", required=True, help="estimate CSV to write")


def run(args) -> int:
    cell, log = load_inputs(args.log, args.cell)
    spec = resolve(args.method, cell, args.model)
    estimator = build(spec, cell)
    note(f"method: {spec.description}")
    estimates = localize(log.sensor_records(), cell, estimator, rate_hz=args.rate_hz)
    n = write_estimates(args.out, estimates)
    counts = Counter(str(e.status) for e in estimates)
    note(f"wrote {n} estimates to {args.out} ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})")
    return 0
