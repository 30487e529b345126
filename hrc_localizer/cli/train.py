"""`hrc-localizer train --cell CELL.toml [--model geo-lstm|lstm] [--epochs N] [--seed N] [--log LOG ...]
--out MODEL.onnx`: train a learned model for a cell on simulated runs (and recordings with truth).

Writes MODEL.onnx, its manifest MODEL.json and the loss curve MODEL.loss.png. Needs the training extra
(PyTorch); without it the command says how to install it, in one line.
"""
from __future__ import annotations

import importlib.util
import sys
import time

from hrc_localizer.errors import InputError

COMMAND = "train"
HELP = "train the Geo-LSTM or the range-only LSTM for a cell (needs the training extra)"
DESCRIPTION = HELP + """

Training data: the simulator's scenarios (task1-3, arm1-3) for the cell, seeds 1-6 for training and 7-8
for validation (split by run, never by window; seeds >= 100 are left for the benchmark), plus every --log
recording with truth columns (added to the training runs). Adam, batch 30, MSE, hidden 32, T = 10.
"""


def add_arguments(parser) -> None:
    parser.add_argument("--cell", required=True, metavar="CELL.toml", help="the cell file to train for")
    parser.add_argument("--model", default="geo-lstm", choices=("geo-lstm", "lstm"), help="network (default geo-lstm)")
    parser.add_argument("--epochs", type=int, default=100, help="training epochs (default 100, paper Sec. IV-A)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the weights and the window order (default 0)")
    parser.add_argument("--log", action="append", default=[], metavar="LOG",
                        help="a CSV sensor log with truth to add to the training runs (repeatable)")
    parser.add_argument("--scenarios", default=None, metavar="A,B,...",
                        help="simulated scenarios to train on (default: all of task1-3, arm1-3)")
    parser.add_argument("--stride", type=int, default=1, help="keep every N-th training window (default 1)")
    parser.add_argument("--threads", type=int, default=1, help="PyTorch threads (default 1)")
    parser.add_argument("--out", required=True, metavar="MODEL.onnx", help="output model (manifest beside it)")


def _progress():
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return lambda it, **kw: tqdm(it, file=sys.stderr, dynamic_ncols=True, **kw)


def run(args) -> int:
    from hrc_localizer.cell import load_cell
    from hrc_localizer.learned import training as tr

    if importlib.util.find_spec("torch") is None:
        raise InputError(tr.TORCH_MISSING)
    if args.epochs < 1:
        raise InputError(f"--epochs must be >= 1, got {args.epochs}")
    if args.stride < 1:
        raise InputError(f"--stride must be >= 1, got {args.stride}")
    if not args.out.endswith(".onnx"):
        raise InputError(f"--out must name a .onnx file, got {args.out!r}")
    import scenarios

    cell = load_cell(args.cell)
    known = list(scenarios.list_scenarios())
    if args.scenarios:
        chosen = tuple(s.strip() for s in args.scenarios.split(",") if s.strip())
        unknown = [s for s in chosen if s not in known]
        if unknown or not chosen:
            raise InputError(f"unknown scenario(s) {', '.join(unknown) or '(none given)'} "
                             f"(choose from {', '.join(sorted(known))})")
    else:
        chosen = tuple(s for s in tr.DataPlan().scenarios if s in known)
    plan = tr.DataPlan(scenarios=chosen, logs=tuple(args.log), stride=args.stride)
    progress = _progress()
    data = tr.build_dataset(cell, plan, progress=progress, clock=time.perf_counter)
    res = tr.train_model(cell, data, args.model, args.out, epochs=args.epochs, seed=args.seed,
                         threads=args.threads, progress=progress, clock=time.perf_counter)
    m = res.manifest.metrics
    print(f"{args.model}: {res.onnx_path} (manifest {res.onnx_path.with_suffix('.json').name}); "
          f"validation 3D RMSE {m['val_rmse_3d_m']:.3f} m (SGL prior {m['val_sgl_prior_rmse_3d_m']:.3f} m), "
          f"best epoch {m['best_epoch']}/{args.epochs}, {res.manifest.training['train_seconds']:.0f} s")
    print(res.plot_message)
    return 0
