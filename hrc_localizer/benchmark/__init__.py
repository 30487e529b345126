"""Table III reproduction: the `benchmark` subcommand's engine.

    from hrc_localizer.benchmark import benchmark
    outputs = benchmark("drill-tasks", seeds=[101, 102, 103], out_dir="out/bench")

Modules: `suites` (scenario sets and run grouping), `seeds` (parsing, training-seed guard), `runner`
(simulate -> calibrated cell -> localise -> per-tick errors; scoring; targets), `metrics` (independent
metric code), `report` (results.json, table.md), `plots` (errors.png, trajectories.png), `paper` (the
published numbers), `progress`. The closed-loop `near-field` suite (Z_d coverage, stops, violations,
task time through the headless runtime) is `safety` with its runs in `safety_runs`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from hrc_localizer.benchmark.runner import METHODS, check_targets, run_suite, score
from hrc_localizer.benchmark.seeds import DEFAULT_SEEDS, check_seeds, parse_seeds
from hrc_localizer.benchmark.suites import SUITES, get_suite

__all__ = ["METHODS", "SUITES", "DEFAULT_SEEDS", "benchmark", "parse_seeds", "check_seeds"]


def benchmark(suite: str, seeds: Sequence[int] = DEFAULT_SEEDS, out_dir: str | Path = "out/benchmark",
              methods: Sequence[str] = METHODS, allow_training_seeds: bool = False, plots: bool = True,
              progress: bool = True, duration_s: float | None = None, command: str = "",
              note: Callable[[str], None] | None = None) -> dict:
    """Run `suite` on `seeds`, write results.json, table.md (and errors.png, trajectories.png when
    `plots` and matplotlib is available) into `out_dir`. Returns {"paths", "scores", "targets", "run"}."""
    from hrc_localizer.benchmark.report import write_outputs
    s = get_suite(suite)
    warnings = check_seeds(list(seeds), allow_training_seeds, warn=note)
    run = run_suite(s, seeds, methods, progress=progress, duration_s=duration_s, note=note)
    run.seed_warnings = warnings
    scores = score(run)
    targets = check_targets(scores, run.info)
    paths = write_outputs(out_dir, run, scores, targets, command)
    if plots:
        from hrc_localizer.benchmark.plots import PlotsUnavailable, plot_errors, plot_trajectories
        try:
            paths["errors"] = plot_errors(run, scores, Path(out_dir) / "errors.png")
            paths["trajectories"] = plot_trajectories(run, Path(out_dir) / "trajectories.png")
        except PlotsUnavailable as exc:
            if note:
                note(f"note: {exc}")
    return {"paths": paths, "scores": scores, "targets": targets, "run": run}
