"""`benchmark`: the Table III reproduction on simulated held-out runs (see docs/benchmark.md)."""
from __future__ import annotations

import shlex
import sys

from hrc_localizer.cli._common import note
from hrc_localizer.errors import InputError

COMMAND = "benchmark"
HELP = "Table III reproduction: every method on held-out simulated runs -> results.json, table.md, errors.png"
DESCRIPTION = """Simulate a suite on held-out seeds, localise every run with every method (using the cell file
an integrator would have after calibration), score each tick against truth with the benchmark's own
metric code, and write DIR/results.json, DIR/table.md (Table III form, with the paper's numbers and a
pass/fail line per target), DIR/errors.png (box plots, Fig. 11) and DIR/trajectories.png.

Suites: drill-tasks (task1..3; a run = one seed, the three tasks pooled, like the paper's Seq 1-3),
arm-trajectories (arm1..3; a run = one trajectory, its seeds pooled).
Seeds a shipped model trained or validated on are refused unless --allow-training-seeds.

Real recordings (every log.csv with a cell file beside it under --datasets):
  real-logs        calibrate on one half of each recording, locate the whole log, score the other half
                   (both folds pooled): the plain fix, wls, robust-ekf and the recommended estimator, with
                   the targets per recording -> DIR/results.json, DIR/table.md (also printed)
  parameter-folds  how the recommended estimator's parameters were chosen: a candidate grid scored on every
                   recording and simulated tuning seeds, leave-one-recording-out (docs/real-data.md)

Closed loop (the headless runtime: localizer, monitor, simulated Panda):
  near-field       task1-3 and the near-field scenarios, plain and with the campaign's faults, 20 s runs:
                   Z_d coverage, stops, nuisance stops, violations, scaled/stopped fractions, task_time_ratio
                   per scenario class and method (default recommended,wls) -> DIR/results.json, DIR/table.md

Runtime speed (docs/benchmark.md, "Runtime speed"):
  runtime-speed    headless runs of the near-field scenarios (x real time by CPU time, per-tick costs), the
                   README demo end to end in a subprocess, and campaign throughput on a Dask LocalCluster,
                   against the speed targets -> DIR/results.json, DIR/table.md (also printed)
"""

REAL_SUITES = ("real-logs", "parameter-folds")
SPEED_SUITE = "runtime-speed"
SAFETY_SUITE = "near-field"


def add_arguments(p) -> None:
    from hrc_localizer.benchmark import DEFAULT_SEEDS, METHODS, SUITES
    from hrc_localizer.benchmark.real_logs import DEFAULT_DATASETS
    p.add_argument("--suite", required=True,
                   choices=list(SUITES) + list(REAL_SUITES) + [SPEED_SUITE, SAFETY_SUITE],
                   help="which suite to run")
    p.add_argument("--datasets", default=str(DEFAULT_DATASETS),
                   help="real suites: directory searched for log.csv + cell files (default: ../shared/datasets)")
    p.add_argument("--recordings", default="", metavar="A,B",
                   help="real-logs: only these recordings (names or log directories, as in the table)")
    p.add_argument("--own-models", type=int, default=0, metavar="EPOCHS",
                   help="real-logs: also train a Geo-LSTM on each calibration half (recording alone, EPOCHS "
                        "epochs) and run the recommended estimator with it (needs the training extra)")
    p.add_argument("--seeds", default=f"{DEFAULT_SEEDS[0]}..{DEFAULT_SEEDS[-1]}",
                   help=f"N..M (inclusive) or N,M,K (default {DEFAULT_SEEDS[0]}..{DEFAULT_SEEDS[-1]}: held out)")
    p.add_argument("--methods", default=None,
                   help=f"comma list, subset of {','.join(METHODS)} (default: all; near-field: recommended,wls)")
    p.add_argument("--uncertainty", default=None, metavar="FILE|none",
                   help="near-field: the uncertainty calibration file (default: the shipped one; none: uncalibrated)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--allow-training-seeds", action="store_true",
                   help="run on seeds a model trained on (warns loudly; numbers are then not held out)")
    p.add_argument("--no-plots", action="store_true", help="skip errors.png and trajectories.png")
    speed = p.add_argument_group("runtime-speed")
    speed.add_argument("--runs", type=int, default=10, help="headless runs, spread over the near-field scenarios (default 10)")
    speed.add_argument("--duration", type=float, default=20.0, help="simulated seconds per headless and campaign run (default 20)")
    speed.add_argument("--demo-duration", type=float, default=60.0,
                       help="seconds of the recorded task2 run (default 60, the README demo; 0 skips it)")
    speed.add_argument("--campaign-runs", type=int, default=40, help="campaign runs on Dask (default 40; 0 skips it)")
    speed.add_argument("--workers", type=int, default=2, help="Dask workers of the campaign (default 2)")
    speed.add_argument("--profile", action="store_true",
                       help="also profile one headless run: DIR/profile.txt, the share of each component")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _methods(text: str) -> list[str]:
    from hrc_localizer.benchmark import METHODS
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in METHODS]
    if not names or bad:
        raise InputError(f"--methods: unknown {', '.join(bad) or '(empty)'} (choose from {', '.join(METHODS)})")
    if len(set(names)) != len(names):
        raise InputError("--methods: a method is repeated")
    return names


def _report(suite_module, out: str, res, command: str) -> int:
    """Write a suite's outputs (its `write_outputs`), print its table (`table_lines`), name the files."""
    paths = suite_module.write_outputs(out, res, command)
    print("\n".join(suite_module.table_lines(res)))
    for path in paths.values():
        note(f"wrote {path}")
    return 0


def _run_real(args, command: str) -> int:
    if args.suite == "real-logs":
        from hrc_localizer.benchmark import real_logs as rl
        only = [r.strip() for r in args.recordings.split(",") if r.strip()]
        if args.own_models < 0:
            raise InputError(f"--own-models must be >= 0, got {args.own_models}")
        res = rl.run_real_logs(args.datasets, args.out, only=only, own_model_epochs=args.own_models,
                               progress=None if args.quiet else (lambda name: note(f"real-logs: {name}")))
        if only and not res.recordings and not res.refused:
            raise InputError(f"--recordings: none of {', '.join(only)} found under {args.datasets}")
        return _report(rl, args.out, res, command)
    from hrc_localizer.benchmark import folds
    res = folds.run_folds(args.datasets, progress=None if args.quiet else (lambda s: note(f"parameter-folds: {s}")))
    return _report(folds, args.out, res, command)


def _run_speed(args, command: str) -> int:
    from hrc_localizer.benchmark import runtime_speed as rs
    if args.runs < 0 or args.campaign_runs < 0 or args.demo_duration < 0:
        raise InputError("--runs, --campaign-runs and --demo-duration must be >= 0")
    if not args.duration > 0 or args.workers <= 0:
        raise InputError("--duration must be > 0 s and --workers >= 1")
    if args.campaign_runs:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise InputError("the campaign part runs on Dask: pip install 'hrc-localizer[campaign]' "
                             "(or --campaign-runs 0)") from None
    cfg = rs.SpeedConfig(rs.nearfield_scenarios(), headless_runs=args.runs, duration_s=args.duration,
                         demo_duration_s=args.demo_duration, campaign_runs=args.campaign_runs, workers=args.workers)
    res = rs.run_runtime_speed(cfg, args.out, note=(lambda _s: None) if args.quiet else note, profile=args.profile)
    return _report(rs, args.out, res, command)


def _run_safety(args, command: str) -> int:
    from hrc_localizer.benchmark import check_seeds, parse_seeds
    from hrc_localizer.benchmark.safety import METHODS, calibration_seeds, run_safety
    seeds = parse_seeds(args.seeds)
    check_seeds(seeds, args.allow_training_seeds, warn=note)
    fitted = sorted(set(seeds) & calibration_seeds(args.uncertainty))
    if fitted and not args.allow_training_seeds:
        raise InputError(f"seeds {fitted} are the uncertainty calibration's: report Z_d coverage on held-out "
                         "seeds (default 101..103) or pass --allow-training-seeds")
    methods = _methods(args.methods) if args.methods is not None else list(METHODS)
    res = run_safety(seeds, args.out, methods, uncertainty=args.uncertainty, progress=not args.quiet, command=command)
    failed = [t for t in res["targets"] if t["pass"] is False]
    for t in failed:
        note(f"FAIL {t['target']}: {t['value']}")
    note(f"{len(res['targets']) - len(failed)} of {len(res['targets'])} targets met")
    for path in res["paths"].values():
        print(path)
    return 0


def run(args) -> int:
    from hrc_localizer.benchmark import METHODS, benchmark, parse_seeds
    command = f"hrc-localizer benchmark {' '.join(shlex.quote(a) for a in sys.argv[2:])}"
    if args.suite == SPEED_SUITE:
        return _run_speed(args, command)
    if args.suite in REAL_SUITES:
        return _run_real(args, command)
    if args.suite == SAFETY_SUITE:
        return _run_safety(args, command)
    if args.uncertainty is not None:
        raise InputError(f"--uncertainty is for the {SAFETY_SUITE} suite")
    seeds = parse_seeds(args.seeds)
    methods = _methods(",".join(METHODS) if args.methods is None else args.methods)
    res = benchmark(args.suite, seeds, args.out, methods, allow_training_seeds=args.allow_training_seeds,
                    plots=not args.no_plots, progress=not args.quiet, command=command, note=note)
    for t in res["targets"]:
        word = "N/A " if t["pass"] is None else ("PASS" if t["pass"] else "FAIL")
        v = t["value"]
        shown = "–" if v is None else (f"{v:.3f}" if "coverage" in t["target"] else f"{v:+.1%}")
        note(f"{word} {t['target']}: {shown}" + (f" ({t['note']})" if t["note"] else ""))
    for name, path in res["paths"].items():
        print(path)
    return 0
