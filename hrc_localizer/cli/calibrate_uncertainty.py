"""`calibrate-uncertainty`: fit the calibrated uncertainty model the monitor's Z_d rests on."""
from __future__ import annotations

import shlex
import sys

from hrc_localizer.cli._common import note
from hrc_localizer.errors import InputError

COMMAND = "calibrate-uncertainty"
HELP = "fit each estimator's covariance calibration (factor, floor) so that Z_d holds the true hand"
DESCRIPTION = """Run task1-3 and the near-field scenarios (plain and with the campaign's faults) through the
headless runtime uncalibrated on calibration seeds, and fit per method the calibration
cov' = factor^2 cov + floor^2 I with the smallest mean Z_d that leaves at most --target of the monitor
ticks of every scenario class with the true hand outside Z_d. Writes (or updates: other methods' entries
are kept) the calibration file, by default the one the package ships (hrc_localizer/models/uncertainty.toml).
The seeds must be apart from those the results are reported on (the benchmark's safety suite: 101..).
--z-d-along normal fits the calibration `run --z-d-along normal` uses (its own [along_normal.NAME] tables:
the runs' monitor sizes Z_d along the hand-robot normal, and the fit judges the error along it).
"""


def add_arguments(p) -> None:
    from hrc_localizer.benchmark.safety_runs import DURATION_S, SCENARIOS
    from hrc_localizer.uncertainty.collect import CALIBRATION_SEEDS, FIT_TARGET
    from hrc_localizer.uncertainty.model import SHIPPED_PATH
    p.add_argument("--methods", default="recommended,wls", help="comma list of --method names (default recommended,wls)")
    p.add_argument("--seeds", default=f"{CALIBRATION_SEEDS[0]}..{CALIBRATION_SEEDS[-1]}",
                   help=f"calibration seeds, N..M or N,M,K (default {CALIBRATION_SEEDS[0]}..{CALIBRATION_SEEDS[-1]})")
    p.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma list (default: task1-3 and the near-field five)")
    p.add_argument("--target", type=float, default=FIT_TARGET,
                   help=f"largest fraction of a class's ticks left outside Z_d (default {FIT_TARGET})")
    p.add_argument("--z-d-along", choices=("largest_axis", "normal"), default="largest_axis",
                   help="the sense of Z_d to calibrate for (as `run --z-d-along`; default largest_axis)")
    p.add_argument("--duration", default=str(DURATION_S), metavar="S|own",
                   help=f"seconds per run (default {DURATION_S:g}); 'own': each scenario's own length (the drill "
                        "tasks whole, 60 s)")
    p.add_argument("--workers", type=int, default=None,
                   help="run on a Dask LocalCluster of this many worker processes (needs the campaign extra; "
                        "default: one by one in this process; the fit is the same)")
    p.add_argument("--out", default=str(SHIPPED_PATH), help="calibration file to write or update (default: the shipped one)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _names(text: str, known, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in known]
    if not names or bad or len(set(names)) != len(names):
        raise InputError(f"--{what}: {', '.join(bad) or 'empty or repeated'} (choose from {', '.join(known)})")
    return names


def _duration(text: str):
    """--duration: seconds (> 0) or 'own'."""
    from hrc_localizer.uncertainty.collect import OWN_DURATION
    if text == OWN_DURATION:
        return OWN_DURATION
    try:
        seconds = float(text)
    except ValueError:
        seconds = float("nan")
    if not (seconds > 0.0 and seconds < float("inf")):
        raise InputError(f"--duration must be a positive number of seconds or '{OWN_DURATION}', got {text!r}")
    return seconds


def run(args) -> int:
    import scenarios as scn
    from hrc_localizer.benchmark import parse_seeds
    from hrc_localizer.methods import METHODS
    from hrc_localizer.uncertainty.collect import calibrate
    if args.workers is not None:
        if args.workers < 1:
            raise InputError(f"--workers must be at least 1, got {args.workers}")
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise InputError("--workers runs on Dask: pip install 'hrc-localizer[campaign]'") from None
    if not 0.0 <= args.target < 0.5:
        raise InputError(f"--target must be in [0, 0.5), got {args.target}")
    command = f"hrc-localizer {COMMAND} {' '.join(shlex.quote(a) for a in sys.argv[2:])}".strip()
    fits = calibrate(_names(args.methods, list(METHODS), "methods"), parse_seeds(args.seeds),
                     _names(args.scenarios, scn.list_scenarios(), "scenarios"), args.target, args.out, command,
                     progress=not args.quiet, z_d_along=args.z_d_along, duration_s=_duration(args.duration),
                     workers=args.workers)
    for name, fit in fits.items():
        for status, f in (("ok", fit.ok), ("degraded", fit.degraded)):
            if f is None:
                continue
            worst = max(f.outside_fraction.items(), key=lambda kv: kv[1])
            note(f"{name} ({status}): factor {f.factor:.2f}, floor {f.floor_m * 1000:.1f} mm, mean k sigma "
                 f"{f.mean_zd_core_m * 1000:.0f} mm; worst class {worst[0]} {worst[1]:.3%} outside")
    print(args.out)
    return 0
