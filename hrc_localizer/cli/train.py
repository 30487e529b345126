"""`hrc-localizer train --cell CELL.toml [--model geo-lstm|lstm] [--log LOG ...] [--scenarios A,B|none]
--out MODEL.onnx`: train a learned model for a cell on simulated runs and/or recordings with truth.

Writes MODEL.onnx, its manifest MODEL.json and the loss curve MODEL.loss.png. Needs the training extra
(PyTorch); without it the command says how to install it, in one line. Every argument is checked, and
every --log read and checked against the cell, before any simulation or training starts.
"""
from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

from hrc_localizer.errors import InputError

COMMAND = "train"
HELP = "train the Geo-LSTM or the range-only LSTM for a cell, on simulation and/or your recordings (needs the training extra)"
DESCRIPTION = HELP + """

Training data: the simulator's scenarios (task1-3, arm1-3) and random hand paths through the whole room
(random-paths) for the cell, seeds 1-6 for training and 7-8 for validation (split by run, never by
window; seeds >= 100 are left for the benchmark); plus every --log recording with truth, checked against
the cell (its ranges must fit the anchor positions given its truth). Validation comes from held-out
recordings when there are any: --val-log, else the last of several --log, else the last 25 % (by time) of
a single one; they then also select the best epoch and give the model's covariance. Mixed with
simulation, recordings carry --real-share of the training loss. --scenarios none trains on recordings
alone; --replay N adds N simulated replays of each training recording's truth path in the cell.
Adam, batch 30, MSE, hidden 32, T = 10.
"""


def add_arguments(parser) -> None:
    parser.add_argument("--cell", required=True, metavar="CELL.toml", help="the cell file to train for")
    parser.add_argument("--model", default="geo-lstm", choices=("geo-lstm", "lstm"), help="network (default geo-lstm)")
    parser.add_argument("--epochs", type=int, default=100, help="training epochs (default 100, paper Sec. IV-A)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the weights and the window order (default 0)")
    parser.add_argument("--log", action="append", default=[], metavar="LOG",
                        help="a CSV sensor log with truth recorded in this cell (repeatable)")
    parser.add_argument("--val-log", action="append", default=[], metavar="LOG",
                        help="a recording held out for validation (repeatable; default: see above)")
    parser.add_argument("--scenarios", default=None, metavar="A,B,...|none",
                        help="simulated scenarios to train on (default: task1-3, arm1-3, random-paths; "
                             "'none': recordings only)")
    parser.add_argument("--replay", type=int, default=0, metavar="N",
                        help="simulated replays of each training recording's truth path (default 0)")
    parser.add_argument("--real-share", type=float, default=None, metavar="S",
                        help="share of the training loss from recordings when mixed with simulation (default 0.5)")
    parser.add_argument("--stride", type=int, default=1, help="keep every N-th training window (default 1)")
    parser.add_argument("--threads", type=int, default=1, help="PyTorch threads (default 1)")
    parser.add_argument("--out", required=True, metavar="MODEL.onnx", help="output model (manifest beside it)")


def _progress():
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return lambda it, **kw: tqdm(it, file=sys.stderr, dynamic_ncols=True, **kw)


def _scenarios(text: str | None, known: list[str], default: tuple[str, ...]) -> tuple[str, ...]:
    if text is None:
        return tuple(s for s in default if s in known)
    if text.strip().lower() == "none":
        return ()
    chosen = tuple(s.strip() for s in text.split(",") if s.strip())
    unknown = [s for s in chosen if s not in known]
    if unknown or not chosen:
        raise InputError(f"--scenarios: unknown scenario(s) {', '.join(unknown) or '(none given)'} "
                         f"(choose from {', '.join(sorted(known))}, or 'none' for recordings only)")
    return chosen


def _check_files(paths: list[str], flag: str) -> None:
    for p in paths:
        if Path(p).is_dir():
            raise InputError(f"{flag}: is a directory, not a CSV sensor log", file=p)
        if not Path(p).is_file():
            raise InputError(f"{flag}: no such sensor log", file=p)


def run(args) -> int:
    from hrc_localizer.cell import load_cell
    from hrc_localizer.learned import training as tr

    if importlib.util.find_spec("torch") is None:
        raise InputError(tr.TORCH_MISSING)
    for flag, value in (("--epochs", args.epochs), ("--stride", args.stride), ("--threads", args.threads)):
        if value < 1:
            raise InputError(f"{flag} must be >= 1, got {value}")
    if args.replay < 0:
        raise InputError(f"--replay must be >= 0, got {args.replay}")
    share = tr.REAL_SHARE if args.real_share is None else args.real_share
    if not 0.0 < share < 1.0:
        raise InputError(f"--real-share must be between 0 and 1 (exclusive), got {share}")
    if not args.out.endswith(".onnx"):
        raise InputError(f"--out must name a .onnx file, got {args.out!r}")
    _check_files(args.log, "--log")
    _check_files(args.val_log, "--val-log")
    import scenarios

    cell = load_cell(args.cell)
    known = list(scenarios.list_scenarios()) + [tr.RANDOM_PATHS]
    chosen = _scenarios(args.scenarios, known, tr.DataPlan().scenarios)
    if not chosen and not args.log:
        raise InputError("--scenarios none needs at least one --log recording to train on")
    plan = tr.DataPlan(scenarios=chosen, logs=tuple(args.log), val_logs=tuple(args.val_log),
                       replay_seeds=tuple(range(1, args.replay + 1)), real_share=share, stride=args.stride,
                       **({} if chosen else {"train_seeds": (), "val_seeds": ()}))
    progress = _progress()
    data = tr.build_dataset(cell, plan, progress=progress, clock=time.perf_counter)
    res = tr.train_model(cell, data, args.model, args.out, epochs=args.epochs, seed=args.seed,
                         threads=args.threads, progress=progress, clock=time.perf_counter)
    m = res.manifest.metrics
    print(f"{args.model}: {res.onnx_path} (manifest {res.onnx_path.with_suffix('.json').name}); "
          f"validation 3D RMSE {m['val_rmse_3d_m']:.3f} m on {m['validation_source']} "
          f"(SGL prior {m['val_sgl_prior_rmse_3d_m']:.3f} m), best epoch {m['best_epoch']}/{args.epochs}, "
          f"{m['train_windows']} training windows ({m['train_windows_from_recordings']} from recordings), "
          f"{res.manifest.training['train_seconds']:.0f} s")
    print(res.plot_message)
    return 0
