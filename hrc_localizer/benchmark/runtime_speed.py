"""`benchmark --suite runtime-speed`: how fast the runtime runs, against the speed targets of the safety campaign
(docs/benchmark.md, "Runtime speed").

Three measurements, each as a user meets it:

* **headless**: single headless runs (`runtime.headless.run_headless`, what `campaign` runs) of the near-field
  scenarios in this process, one after the other on one core, after a warm-up run whose start-up (imports,
  model and robot loading) is reported on its own. Per run: CPU time (`time.process_time`, which other
  processes on a shared machine do not inflate) of the simulation and of the run, and wall time; pooled
  over the runs, the per-tick costs of the 1 kHz monitor and the 20 Hz localizer (wall time per tick, as the
  loop measures it: a busy machine inflates its tails).
* **recorded**: the README demo (`hrc-localizer run --scenario task2 --duration 60 --out X.mcap`) in a
  subprocess, from process start to exit: wall time, CPU time of the process and its helper processes
  (`RUSAGE_CHILDREN`), and the summary's tick p99.
* **campaign**: N runs of the near-field scenarios (recommended and wls, as `campaign` plans them) on a Dask
  `LocalCluster` with K workers: runs per minute and the projected time of 1000 runs, by wall time (what
  this machine did, with whatever else ran on it) and by CPU time (what K free cores would do).

Nothing here tunes or checks the runtime; `results.json` keeps every number, `table.md` the table printed.
"""
from __future__ import annotations

import json
import math
import os
import resource
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from hrc_localizer.runtime.timing import Stopwatch

# the targets (issue 12): real-time factors, the demo's 20 Hz tick p99, a campaign's size and time budget
HEADLESS_TARGET_X = 100.0
RECORDED_TARGET_X = 20.0
RECORDED_TICK_P99_TARGET_US = 2000.0
DEMO = ("task2", 60.0)  # the run those two targets are for (scenario, simulated seconds)
CAMPAIGN_TARGET_RUNS = 1000
CAMPAIGN_TARGET_S = 600.0
CAMPAIGN_TARGET_RUN_S = 20.0  # simulated seconds of each of those runs
WARM_UP_S = 2.0  # simulated seconds of the warm-up run (imports, model loading) before the timed runs
PERCENTILES = (10, 50, 90)
NS_PER_US = 1000


@dataclass(frozen=True)
class SpeedConfig:
    """What the suite runs. durations in simulated seconds; `headless_runs` and `campaign_runs` are runs,
    spread over `scenarios` in turn (seeds 1, 2, ...); `campaign_runs` 0 skips the campaign, and
    `demo_duration_s` 0 skips the recorded run."""

    scenarios: tuple[str, ...]
    headless_runs: int = 10
    duration_s: float = 20.0
    demo_scenario: str = "task2"
    demo_duration_s: float = 60.0
    campaign_runs: int = 40
    workers: int = 2
    campaign_methods: tuple[str, ...] = ("recommended", "wls")


def nearfield_scenarios() -> tuple[str, ...]:
    """The scenarios whose file declares kind = "nearfield" (the campaign's)."""
    from scenarios import config
    return tuple(s for s in config.list_scenarios() if config.load_scenario(s).get("kind") == "nearfield")


def _pct(values, q) -> float | None:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else None


def _one_headless(scenario: str, seed: int, duration_s: float) -> tuple[dict, object]:
    """(row, loop trace) of one headless run, timed."""
    from hrc_localizer.runtime.headless import run_headless
    from hrc_localizer.runtime.inputs import RunOptions, inputs_for
    watch = Stopwatch()
    inputs = inputs_for(RunOptions(scenario=scenario, seed=seed, duration_s=duration_s, plot=False))
    simulate_cpu_s = watch.cpu_s
    traces: list = []
    summary = run_headless(inputs, traces)
    cpu, wall = watch.cpu_s, watch.wall_s
    trace = traces[0]
    sim_s = trace.loop_ns / 1e9
    return {"scenario": scenario, "seed": seed, "sim_s": sim_s, "simulate_cpu_s": simulate_cpu_s,
            "run_cpu_s": cpu - simulate_cpu_s, "cpu_s": cpu, "wall_s": wall,
            "x_realtime_cpu": sim_s / cpu if cpu > 0 else None, "x_realtime_wall": sim_s / wall,
            "loop_wall_s": trace.wall_s,
            "monitor_wall_s": sum(trace.monitor_tick_ns) / 1e9, "localizer_wall_s": sum(trace.localizer_tick_ns) / 1e9,
            "violations": summary.get("violations")}, trace


def measure_headless(cfg: SpeedConfig, note: Callable[[str], None]) -> dict:
    """Warm-up, then `cfg.headless_runs` timed headless runs; per run rows and pooled numbers."""
    watch = Stopwatch()
    _one_headless(cfg.scenarios[0], 0, WARM_UP_S)
    start_up = {"cpu_s": watch.cpu_s, "wall_s": watch.wall_s, "sim_s": WARM_UP_S}
    rows, monitor_ns, localizer_ns = [], [], []
    for i in range(cfg.headless_runs):
        scenario = cfg.scenarios[i % len(cfg.scenarios)]
        row, trace = _one_headless(scenario, 1 + i // len(cfg.scenarios), cfg.duration_s)
        rows.append(row)
        monitor_ns += trace.monitor_tick_ns
        localizer_ns += trace.localizer_tick_ns
        note(f"runtime-speed: headless {scenario} seed {row['seed']}: {row['x_realtime_cpu']:.1f}x real time (CPU)")
    x = [r["x_realtime_cpu"] for r in rows]
    cpu_per_sim_s = [r["cpu_s"] / r["sim_s"] for r in rows]
    loop_wall = sum(r["loop_wall_s"] for r in rows)
    return {
        "start_up": start_up, "runs": rows,
        "x_realtime_cpu": {f"p{q}": _pct(x, q) for q in PERCENTILES},
        "x_realtime_wall_median": _pct([r["x_realtime_wall"] for r in rows], 50),
        "cpu_s_per_sim_s_median": _pct(cpu_per_sim_s, 50),
        "simulate_cpu_fraction": sum(r["simulate_cpu_s"] for r in rows) / max(sum(r["cpu_s"] for r in rows), 1e-12),
        "monitor_tick_us": {"p50": _pct(monitor_ns, 50) / NS_PER_US, "p99": _pct(monitor_ns, 99) / NS_PER_US,
                            "max": max(monitor_ns) / NS_PER_US} if monitor_ns else None,
        "localizer_tick_us": {"p50": _pct(localizer_ns, 50) / NS_PER_US, "p99": _pct(localizer_ns, 99) / NS_PER_US,
                              "max": max(localizer_ns) / NS_PER_US} if localizer_ns else None,
        # shares of the loop's wall time (the rest: trace keeping, the pacer, the loop itself)
        "monitor_loop_fraction": sum(r["monitor_wall_s"] for r in rows) / loop_wall if loop_wall else None,
        "localizer_loop_fraction": sum(r["localizer_wall_s"] for r in rows) / loop_wall if loop_wall else None,
    }


def _cli_command() -> list[str]:
    """The `hrc-localizer` a user runs: the console script beside this interpreter, else the module."""
    script = Path(sys.executable).with_name("hrc-localizer")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from hrc_localizer.cli import main; sys.exit(main())"]


def measure_recorded(cfg: SpeedConfig, directory: Path) -> dict:
    """The README demo in a subprocess, end to end (with its plot, as the README runs it)."""
    out, summary_path = directory / f"{cfg.demo_scenario}.mcap", directory / f"{cfg.demo_scenario}.json"
    cmd = _cli_command() + ["run", "--scenario", cfg.demo_scenario, "--duration", f"{cfg.demo_duration_s:g}",
                            "--out", str(out), "--summary", str(summary_path)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    watch = Stopwatch()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = watch.wall_s
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"the recorded run failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"command": "hrc-localizer " + " ".join(cmd[len(_cli_command()):]), "sim_s": cfg.demo_duration_s,
            "wall_s": wall, "x_realtime_wall": cfg.demo_duration_s / wall,
            "cpu_s_all_processes": cpu, "tick_p99_us": summary.get("tick_p99_us"),
            "tick_median_us": summary.get("tick_median_us"), "monitor_tick_p99_us": summary.get("monitor_tick_p99_us"),
            "loop_wall_s": summary.get("wall_s"), "loop_x_realtime": summary.get("speedup_vs_realtime"),
            "deadline_misses": summary.get("deadline_misses")}


def measure_campaign(cfg: SpeedConfig, directory: Path) -> dict:
    """`cfg.campaign_runs` campaign runs on a LocalCluster of `cfg.workers` workers (cluster start included)."""
    from hrc_localizer.campaign.execute import run_tasks
    from hrc_localizer.campaign.plan import plan
    from hrc_localizer.campaign.results import ResultStore
    per_scenario = math.ceil(cfg.campaign_runs / (len(cfg.scenarios) * len(cfg.campaign_methods)))
    tasks = plan(cfg.scenarios, per_scenario, 0, cfg.campaign_methods, cfg.duration_s)[:cfg.campaign_runs]
    store = ResultStore(directory / "campaign")
    res = run_tasks(tasks, store, workers=cfg.workers)
    rows = store.finished()
    if res["failed"] or len(rows) != len(tasks):
        raise RuntimeError(f"campaign: {res['failed']} of {len(tasks)} runs failed (see {store.path})")
    wall = res["wall_s"]
    cpu = [r["cpu_s"] for r in rows]
    busy = sum(r["wall_s"] for r in rows) / cfg.workers  # the workers' busy time, were they never idle
    overhead = max(wall - busy, 0.0)  # cluster start-up, scheduling, imports and warm-up in the workers
    per_run_wall = busy / len(rows)
    cpu_median = _pct(cpu, 50)
    # 1000 runs of this length: the overhead once, then the runs at the measured pace (wall), or each on a
    # core of its own at its median CPU time (a machine with nothing else running)
    return {"runs": len(rows), "workers": cfg.workers, "duration_s": cfg.duration_s, "wall_s": wall,
            "runs_per_min": 60.0 * len(rows) / wall, "overhead_s": overhead,
            "run_cpu_s": {f"p{q}": _pct(cpu, q) for q in PERCENTILES},
            "projected_1000_wall_s": overhead + CAMPAIGN_TARGET_RUNS * per_run_wall,
            "projected_1000_cpu_s": overhead + CAMPAIGN_TARGET_RUNS * cpu_median / cfg.workers,
            "x_realtime_per_core_cpu": cfg.duration_s / cpu_median}


# where a headless run's time goes: own time (cProfile tottime) of the functions in these source paths, first
# match wins; a function outside them (numpy, builtins) counts for its callers, in proportion to the time it
# spent for each, up to ATTRIBUTION_DEPTH callers up; what is left is OTHER (the loop, the trace)
COMPONENTS = (
    ("monitor: separation (Pinocchio + coal)", ("robot_bridge/separation.py",)),
    ("monitor: stop simulation (Ruckig)", ("robot_bridge/stopping.py",)),
    ("monitor: SSM and decision", ("robot_bridge/monitor.py", "robot_bridge/ssm.py")),
    ("robot program (trajectory player)", ("robot_bridge/trajectory.py", "runtime/programs.py")),
    ("simulated robot port, records", ("robot_bridge/port.py", "runtime/robot.py", "robot_bridge/records.py")),
    ("estimator (EKF, snapshot fix, Geo-LSTM)", ("hrc_localizer/estimators/", "hrc_localizer/learned/", "onnxruntime")),
    ("integrity monitor", ("hrc_localizer/integrity/",)),
    ("parsing, front end, watchdog", ("firmware_io/", "hrc_localizer/frontend.py", "hrc_localizer/height.py")),
    ("summary (true safety against the truth)", ("runtime/summary.py", "runtime/outcome.py", "runtime/coverage.py")),
    ("simulation (scenario, device bytes)", ("scenarios/", "runtime/devices.py", "runtime/inputs.py")),
)


OTHER = "other (the loop, the trace, start-up)"
ATTRIBUTION_DEPTH = 6


def _component(filename: str) -> str | None:
    return next((name for name, paths in COMPONENTS if any(p in filename for p in paths)), None)


def component_shares(stats: dict) -> dict[str, float]:
    """Own time (s) per component from `pstats.Stats.stats` ({func: (cc, nc, tottime, cumtime, callers)})."""
    shares = {name: 0.0 for name, _paths in COMPONENTS} | {OTHER: 0.0}

    def attribute(func, seconds: float, depth: int) -> None:
        name = _component(func[0])
        callers = stats[func][4] if func in stats else {}
        if name is not None or depth >= ATTRIBUTION_DEPTH or not callers:
            shares[name or OTHER] += seconds
            return
        spent = sum(c[2] for c in callers.values())  # this function's own time, per caller
        for caller, c in callers.items():
            share = c[2] / spent if spent > 0 else 1.0 / len(callers)
            attribute(caller, seconds * share, depth + 1)

    for func, (_cc, _nc, tottime, _ct, _callers) in stats.items():
        attribute(func, tottime, 0)
    return shares


def profile_headless(cfg: SpeedConfig, path: Path, top: int = 40) -> dict:
    """One headless run of the first scenario under cProfile (after the warm-up): the share of each
    component (COMPONENTS) and the `top` functions by own time into `path`. cProfile's overhead falls on
    every Python call, so the shares lean toward call-heavy code; the absolute times are inflated."""
    import cProfile
    import io
    import pstats
    _one_headless(cfg.scenarios[0], 0, WARM_UP_S)
    prof = cProfile.Profile()
    prof.enable()
    _one_headless(cfg.scenarios[0], 1, cfg.duration_s)
    prof.disable()
    stats = pstats.Stats(prof)
    shares = component_shares(stats.stats)
    total = sum(shares.values())
    text = io.StringIO()
    pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(top)
    lines = [f"cProfile of one headless run: {cfg.scenarios[0]} seed 1, {cfg.duration_s:g} s (times inflated by "
             "the profiler)", "", "| component | share of own time |", "|---|---|"]
    lines += [f"| {name} | {share / total:.1%} |" for name, share in sorted(shares.items(), key=lambda kv: -kv[1])]
    path.write_text("\n".join(lines) + "\n\n" + text.getvalue(), encoding="utf-8")
    return {"path": str(path), "total_s": total, "shares": {k: v / total for k, v in shares.items()}}


def machine_load() -> dict:
    """What else the machine was doing: cores and load averages (1, 5, 15 min)."""
    return {"cpus": os.cpu_count(), "loadavg": list(os.getloadavg())}


@dataclass
class SpeedResult:
    config: SpeedConfig
    load_before: dict
    load_after: dict = field(default_factory=dict)
    headless: dict | None = None
    recorded: dict | None = None
    campaign: dict | None = None
    profile: dict | None = None


def run_runtime_speed(cfg: SpeedConfig, out_dir: str | Path, note: Callable[[str], None] = lambda _s: None,
                      profile: bool = False) -> SpeedResult:
    """Run the three measurements (those `cfg` does not skip) with outputs in `out_dir`; `profile` adds
    DIR/profile.txt (`profile_headless`), made after the timed runs so that it does not slow them."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = SpeedResult(cfg, machine_load())
    if cfg.headless_runs > 0:
        res.headless = measure_headless(cfg, note)
    if cfg.demo_duration_s > 0:
        note(f"runtime-speed: recorded run of {cfg.demo_scenario}, {cfg.demo_duration_s:g} s, in a subprocess")
        res.recorded = measure_recorded(cfg, out)
    if cfg.campaign_runs > 0:
        note(f"runtime-speed: campaign of {cfg.campaign_runs} runs on {cfg.workers} Dask workers")
        with tempfile.TemporaryDirectory(dir=out) as d:
            res.campaign = measure_campaign(cfg, Path(d))
    if profile:
        note(f"runtime-speed: profiling one headless run of {cfg.scenarios[0]}")
        res.profile = profile_headless(cfg, out / "profile.txt")
    res.load_after = machine_load()
    return res


def _f(v, fmt="{:.1f}") -> str:
    return "-" if v is None else fmt.format(v)


def _verdict(ok: bool | None) -> str:
    return "N/A" if ok is None else ("PASS" if ok else "FAIL")


def table_lines(res: SpeedResult) -> list[str]:
    """The table of every measurement, its target and the ratios between them."""
    h, r, c = res.headless, res.recorded, res.campaign
    lines = ["| measurement | value | target | verdict |", "|---|---|---|---|"]
    if h is not None:
        x = h["x_realtime_cpu"]
        lines += [
            f"| headless x real time (CPU; median / p10 / p90 over {len(h['runs'])} runs of {res.config.duration_s:g} s) "
            f"| {_f(x['p50'])} / {_f(x['p10'])} / {_f(x['p90'])} | >= {HEADLESS_TARGET_X:g} | {_verdict(x['p50'] >= HEADLESS_TARGET_X)} |",
            f"| headless x real time (wall, median) | {_f(h['x_realtime_wall_median'])} | | |",
            f"| headless CPU per simulated second (median) | {_f(h['cpu_s_per_sim_s_median'] * 1e3, '{:.0f}')} ms "
            f"(simulation {h['simulate_cpu_fraction']:.0%} of it) | <= {1e3 / HEADLESS_TARGET_X:g} ms | |",
            f"| start-up (first {WARM_UP_S:g} s run: imports, models) | {h['start_up']['cpu_s']:.2f} s CPU | | |",
            f"| monitor tick p50 / p99 / max (wall) | {_f(h['monitor_tick_us']['p50'])} / {_f(h['monitor_tick_us']['p99'])} "
            f"/ {_f(h['monitor_tick_us']['max'], '{:.0f}')} us | | |",
            f"| localizer tick p50 / p99 / max (wall) | {_f(h['localizer_tick_us']['p50'], '{:.0f}')} / "
            f"{_f(h['localizer_tick_us']['p99'], '{:.0f}')} / {_f(h['localizer_tick_us']['max'], '{:.0f}')} us | | |",
            f"| loop time in the monitor / the localizer | {h['monitor_loop_fraction']:.0%} / {h['localizer_loop_fraction']:.0%} | | |",
            f"| localizer tick / 50 monitor ticks (p50) | {h['localizer_tick_us']['p50'] / (50 * h['monitor_tick_us']['p50']):.2f} | | |"]
    if r is not None:
        demo = (res.config.demo_scenario, r["sim_s"]) == DEMO  # only the README demo is judged
        p99 = r["tick_p99_us"]
        lines += [
            f"| recorded run end to end ({r['sim_s']:g} s of {res.config.demo_scenario}) | {r['wall_s']:.1f} s wall = "
            f"{r['x_realtime_wall']:.1f}x real time | >= {RECORDED_TARGET_X:g}x for {DEMO[0]} {DEMO[1]:g} s "
            f"| {_verdict(r['x_realtime_wall'] >= RECORDED_TARGET_X if demo else None)} |",
            f"| recorded run: 20 Hz tick p99 (summary tick_p99_us) | {_f(p99, '{:.0f}')} us "
            f"| <= {RECORDED_TICK_P99_TARGET_US:g} us | {_verdict(p99 <= RECORDED_TICK_P99_TARGET_US if demo and p99 is not None else None)} |",
            f"| recorded run: CPU of all its processes / loop only x real time | {r['cpu_s_all_processes']:.1f} s / "
            f"{_f(r['loop_x_realtime'])}x | | |"]
    if h is not None and r is not None:
        lines.append(f"| headless (CPU, median) / recorded end to end (wall) | {h['x_realtime_cpu']['p50'] / r['x_realtime_wall']:.1f} | | |")
    if c is not None:
        # the target is for runs of CAMPAIGN_TARGET_RUN_S: a projection from other lengths is not judged
        judged = c["duration_s"] == CAMPAIGN_TARGET_RUN_S
        need_x = CAMPAIGN_TARGET_RUNS * CAMPAIGN_TARGET_RUN_S / CAMPAIGN_TARGET_S / c["workers"]
        lines += [
            f"| campaign: {c['runs']} runs of {c['duration_s']:g} s on {c['workers']} workers | {c['wall_s']:.0f} s = "
            f"{c['runs_per_min']:.1f} runs/min (overhead {c['overhead_s']:.0f} s) | | |",
            f"| campaign: projected {CAMPAIGN_TARGET_RUNS} runs of {c['duration_s']:g} s, by wall / by CPU "
            f"| {c['projected_1000_wall_s']:.0f} s / {c['projected_1000_cpu_s']:.0f} s "
            f"| <= {CAMPAIGN_TARGET_S:g} s for {CAMPAIGN_TARGET_RUN_S:g} s runs "
            f"| {_verdict(c['projected_1000_cpu_s'] <= CAMPAIGN_TARGET_S if judged else None)} (CPU) |",
            f"| campaign: per run CPU median (x real time per core) | {c['run_cpu_s']['p50']:.2f} s "
            f"({c['x_realtime_per_core_cpu']:.1f}x) | >= {need_x:.1f}x | |"]
    if res.profile is not None:
        top = sorted(res.profile["shares"].items(), key=lambda kv: -kv[1])[:4]
        lines.append(f"| where the time goes (cProfile, {Path(res.profile['path']).name}) | "
                     + "; ".join(f"{name} {share:.0%}" for name, share in top) + " | | |")
    b, a = res.load_before, res.load_after
    lines += ["", f"Machine: {b['cpus']} CPUs; load average (1/5/15 min) {', '.join(f'{v:.2f}' for v in b['loadavg'])} "
                  f"before, {', '.join(f'{v:.2f}' for v in a.get('loadavg', []))} after. CPU-time figures do not count "
                  "other processes; wall-time figures (per-tick costs, end to end) do."]
    return lines


def write_outputs(out_dir: str | Path, res: SpeedResult, command: str) -> dict[str, Path]:
    """DIR/results.json (every number) and DIR/table.md."""
    out = Path(out_dir)
    results = {"suite": "runtime-speed", "command": command, "config": asdict(res.config),
               "load_before": res.load_before, "load_after": res.load_after, "headless": res.headless,
               "recorded": res.recorded, "campaign": res.campaign, "profile": res.profile}
    paths = {"results": out / "results.json", "table": out / "table.md"}
    paths["results"].write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    paths["table"].write_text("# Benchmark `runtime-speed`\n\n" + "\n".join(table_lines(res)) + "\n", encoding="utf-8")
    return paths
