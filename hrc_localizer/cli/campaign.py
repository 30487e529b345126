"""`campaign`: a Monte-Carlo safety campaign of randomised headless runs on Dask (docs/campaign.md)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from hrc_localizer.cli._common import Z_D_ALONG_NORMAL_WARNING, note, positive
from hrc_localizer.errors import InputError

COMMAND = "campaign"
HELP = "Monte-Carlo safety campaign: randomised runs on Dask, violation bounds, report, worst runs recorded"
DESCRIPTION = HELP + """

Each run draws its world (worker start and timing, approach speed and direction, NLOS bursts, dropouts,
anchor failures, barometer drift) from the scenario's documented distributions, seeded per run: run i of a
scenario meets the same world with every --method. Runs are headless (no recording, the localizer inline,
otherwise the code of `run`) and execute on Dask: a LocalCluster of --workers processes here, or an
existing cluster with --scheduler tcp://HOST:8786 (start one with `dask scheduler` and, on each machine with
hrc-localizer installed, `dask worker tcp://HOST:8786 --nthreads 1`). Results are appended per run to
DIR/runs.jsonl: running the same command again resumes. DIR/report.md gives, per scenario and method,
violations with the 95 % Clopper-Pearson upper bound, separations and margins, Z_d coverage, stops and task
time; the K runs with the smallest true margin are re-run with a full recording into DIR/worst/ (open them
with `hrc-localizer replay`). --report-only writes the report from the runs finished so far, running none.
--verify N asks whether the stored runs speak for this build: it re-makes N of them here (half the smallest
margins, half the most injected faults), compares every field but the timings, writes DIR/verify.json and
exits 1 if any run came out different.
"""


def add_arguments(p) -> None:
    p.add_argument("--scenarios", required=True, help="comma-separated scenario names (see `simulate --list`)")
    p.add_argument("--runs", type=int, required=True, help="runs per scenario (and per method)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--method", action="append", default=None, metavar="M",
                   help="estimator(s) to compare, repeatable (default: recommended and wls)")
    p.add_argument("--duration", type=positive, help="seconds per run (default: the scenario's own)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per CPU)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--monitor-parts", choices=("closest", "near"), default="closest",
                   help="robot parts the safety monitor holds to their own S_p (as `run --monitor-parts`; "
                        "use its own --out)")
    p.add_argument("--z-d-along", choices=("largest_axis", "normal"), default="largest_axis",
                   help="what Z_d bounds (as `run --z-d-along`; use its own --out)")
    p.add_argument("--worst", type=int, default=3, help="re-run this many worst runs with a recording (default 3)")
    p.add_argument("--out", required=True, help="campaign directory (runs.jsonl, report.md, worst/)")
    only = p.add_mutually_exclusive_group()
    only.add_argument("--report-only", action="store_true",
                      help="run nothing: write DIR/report.md from the planned runs finished so far (a campaign "
                           "that was interrupted, or is still running in DIR)")
    only.add_argument("--verify", type=int, metavar="N",
                      help="run nothing new: re-make N stored runs with this build and compare them (exit 1 on "
                           "a difference)")


def _progress(done: int, total: int, elapsed_s: float) -> None:
    rate = done / elapsed_s if elapsed_s > 0 else 0.0
    eta = (total - done) / rate if rate > 0 else float("nan")
    end = "\n" if done == total else ""
    print(f"\r  {done}/{total} runs  {rate:.2f} runs/s  ETA {eta:5.0f} s", end=end, file=sys.stderr, flush=True)


def _validate(args) -> tuple[list[str], list[str]]:
    import scenarios
    from hrc_localizer.methods import METHODS
    names = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    if not names:
        raise InputError("--scenarios names no scenario")
    unknown = [s for s in names if s not in scenarios.list_scenarios()]
    if unknown:
        raise InputError(f"unknown scenario(s) {', '.join(unknown)} (known: {', '.join(scenarios.list_scenarios())})")
    methods = args.method or ["recommended", "wls"]
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise InputError(f"unknown method(s) {', '.join(bad)} (choose from {', '.join(METHODS)})")
    if args.runs <= 0:
        raise InputError(f"--runs must be positive, got {args.runs}")
    if args.workers is not None and args.workers <= 0:
        raise InputError(f"--workers must be positive, got {args.workers}")
    if args.worst < 0:
        raise InputError(f"--worst must be >= 0, got {args.worst}")
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InputError("campaigns run on Dask: pip install 'hrc-localizer[campaign]'") from None
    _check_calibrated(methods, args.z_d_along)
    if args.z_d_along == "normal":
        note(Z_D_ALONG_NORMAL_WARNING)
    return names, list(dict.fromkeys(methods))


def _check_calibrated(methods, z_d_along: str) -> None:
    """Before any run: every method has a calibration for Z_d in this sense (or none at all), as each run
    will ask (`methods.uncertainty`); `InputError` naming the command that fits a missing one."""
    import scenarios
    from hrc_localizer import methods as m
    from hrc_localizer.cell import load_cell
    cell = load_cell(scenarios.default_cell_path())
    for method in methods:
        m.uncertainty(m.resolve(method, cell), z_d_along=z_d_along)


def record_worst(rows: list[dict], k: int, directory: Path) -> list[Path]:
    """Re-run the k runs with the smallest true margin to S_p (violations first) with a full recording."""
    from hrc_localizer.runtime.inputs import RunOptions
    from hrc_localizer.runtime.session import run as run_session
    ranked = sorted((r for r in rows if r.get("min_margin_m") is not None), key=lambda r: r["min_margin_m"])[:k]
    out = []
    for r in ranked:
        path = directory / (r["run_id"].replace("/", "-") + ".mcap")
        method = None if r["requested"] == "recommended" else r["requested"]
        run_session(RunOptions(scenario=r["scenario"], seed=r["run_seed"], method=method, overrides=r["overrides"],
                               monitor_parts=r.get("monitor_parts", "closest"),
                               z_d_along=r.get("z_d_along", "largest_axis"),
                               duration_s=r.get("duration_s"), out=str(path), summary=str(path.with_suffix(".json")),
                               plot=False), note=lambda *_: None)
        out.append(path)
    return out


def _planned_rows(store, tasks) -> list[dict]:
    """The finished runs of `store` that `tasks` plans (a directory may hold more)."""
    wanted = {t.run_id for t in tasks}
    return [r for r in store.finished() if r["run_id"] in wanted]


def _description(names: list[str], methods: list[str], seed: int) -> str:
    return f"scenarios {', '.join(names)}; methods {', '.join(methods)}; seed {seed}"


def _report_only(out: Path, tasks, names: list[str], methods: list[str], seed: int) -> int:
    """DIR/report.md from the finished runs among `tasks`, running none and writing nothing else."""
    from hrc_localizer.campaign.report import write_report
    from hrc_localizer.campaign.results import ResultStore
    store = ResultStore(out, read_only=True)
    if not store.path.is_file():
        raise InputError(f"no campaign results in {out} (no {store.path.name})")
    rows = _planned_rows(store, tasks)
    info = {"description": _description(names, methods, seed),
            "runs finished": f"{len(rows)} of the {len(tasks)} planned (report only: the campaign is unfinished)"
            if len(rows) < len(tasks) else len(rows),
            "simulated time (s)": round(sum(r.get("duration_s") or 0.0 for r in rows), 1)}
    report = write_report(out, rows, info)
    note(f"report: {report} ({len(rows)} of {len(tasks)} runs)")
    print(json.dumps({"runs": len(rows), "planned": len(tasks), "report": str(report)}))
    return 0


def _verify(out: Path, tasks, k: int) -> int:
    """Re-make k stored runs here and compare (campaign.verify); DIR/verify.json; 1 if any differs."""
    from hrc_localizer.campaign.results import ResultStore
    from hrc_localizer.campaign.verify import verify
    if k <= 0:
        raise InputError(f"--verify must be positive, got {k}")
    store = ResultStore(out, read_only=True)
    rows = _planned_rows(store, tasks)
    if not rows:
        raise InputError(f"no finished runs of this plan in {out} to verify")
    note(f"campaign: re-making {min(k, len(rows))} of {len(rows)} stored runs with this build")
    results = verify(rows, tasks, k, progress=lambda i, n: print(f"\r  {i}/{n} runs", end="\n" if i == n else "",
                                                                   file=sys.stderr, flush=True))
    for r in results:
        what = "identical" if r["identical"] else "DIFFERENT in " + ", ".join(r["differences"])
        note(f"  {r['run_id']}  margin {r['margin_m'] if r['margin_m'] is None else round(r['margin_m'], 3)} m, "
             f"{r['faults']} injected faults: {what}")
    same = sum(r["identical"] for r in results)
    path = out / "verify.json"
    path.write_text(json.dumps({"verified": len(results), "identical": same, "runs": results}, indent=1) + "\n")
    note(f"{same} of {len(results)} re-made runs identical ({path})")
    return 0 if same == len(results) else 1


def run(args) -> int:
    from hrc_localizer.campaign.execute import run_tasks
    from hrc_localizer.campaign.plan import plan
    from hrc_localizer.campaign.report import write_report
    from hrc_localizer.campaign.results import ResultStore

    names, methods = _validate(args)
    out = Path(args.out)
    tasks = plan(names, args.runs, args.seed, methods, args.duration, args.monitor_parts, args.z_d_along)
    if args.report_only:
        return _report_only(out, tasks, names, methods, args.seed)
    if args.verify is not None:
        return _verify(out, tasks, args.verify)
    store = ResultStore(out)
    where = args.scheduler or f"a local cluster of {args.workers or 'one worker per CPU'}"
    note(f"campaign: {len(tasks)} runs ({args.runs} x {len(names)} scenarios x {len(methods)} methods) on {where}")
    try:
        stats = run_tasks(tasks, store, workers=args.workers, scheduler=args.scheduler, progress=_progress)
    except KeyboardInterrupt:  # every finished run is in the store already; say how to go on
        note(f"\ncampaign interrupted: {len(_planned_rows(store, tasks))} of {len(tasks)} planned runs are in "
             f"{out / 'runs.jsonl'}; the same command resumes, --report-only reports them")
        raise
    rows = _planned_rows(store, tasks)
    note(f"ran {stats['ran']} (resumed past {stats['skipped']}), {stats['failed']} failed, "
         f"{stats['wall_s']:.0f} s")
    worst = record_worst(rows, args.worst, out / "worst") if args.worst else []
    sim_s = sum(r.get("duration_s") or 0.0 for r in rows)
    info = {"description": _description(names, methods, args.seed)
            + ("" if args.monitor_parts == "closest" else f"; monitor parts {args.monitor_parts}")
            + ("" if args.z_d_along == "largest_axis" else f"; Z_d along the {args.z_d_along}"),
            "runs finished": len(rows), "runs failed": len(store.failures()),
            "wall time of this invocation (s)": round(stats["wall_s"], 1),
            "simulated time (s)": round(sim_s, 1), "executor": where,
            "worst runs recorded": ", ".join(str(p.relative_to(out)) for p in worst) or "none"}
    report = write_report(out, rows, info)
    note(f"report: {report}")
    for r in store.failures()[:5]:
        note(f"failed: {r['run_id']}: {r['error']}")
    print(json.dumps({"runs": len(rows), "failed": len(store.failures()), "report": str(report)}))
    return 0
