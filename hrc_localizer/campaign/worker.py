"""One campaign run, executed on a Dask worker (a top-level function of plain data: it pickles)."""
from __future__ import annotations

from hrc_localizer.campaign.plan import RunTask

# the summary's numbers a campaign keeps per run (deterministic: the same run gives the same values)
RESULT_KEYS = ("violations", "contacts", "min_separation_m", "min_margin_m", "first_violation_t_s",
               "scaled_fraction", "stopped_fraction", "clear_fraction", "mean_scale", "task_time_ratio",
               "cycles_completed", "estimate_rmse_m", "estimate_p95_m", "zd_ticks", "zd_outside_fraction",
               "robot_faults", "stops", "nuisance_stops", "moving_fraction", "method",
               "task_time_ratio_lower_bound")  # (since 24 Dec 2026: older stored rows lack it, `verify`)
# the row's keys that measure the worker rather than the run (they differ from run to run of the same task)
TIMING_KEYS = ("wall_s", "cpu_s")


def execute(task: RunTask) -> dict:
    """Simulate the task's world and run it headless; the result row (RESULT_KEYS, the task, wall and CPU
    time: not deterministic, kept for throughput figures)."""
    from hrc_localizer.runtime.headless import run_headless
    from hrc_localizer.runtime.inputs import RunOptions, inputs_for
    from hrc_localizer.runtime.timing import Stopwatch
    watch = Stopwatch()
    method = None if task.method == "recommended" else task.method
    inputs = inputs_for(RunOptions(scenario=task.scenario, seed=task.run_seed, method=method,
                                   duration_s=task.duration_s, overrides=dict(task.overrides), plot=False,
                                   monitor_parts=task.monitor_parts, z_d_along=task.z_d_along))
    summary = run_headless(inputs)
    row = {"run_id": task.run_id, "scenario": task.scenario, "index": task.index, "requested": task.method,
           "run_seed": task.run_seed, "overrides": task.overrides, "duration_s": inputs.duration_ns / 1e9}
    row.update({k: summary.get(k) for k in RESULT_KEYS})
    if task.monitor_parts != "closest":  # (rows of the default keep the keys they always had)
        row["monitor_parts"] = task.monitor_parts
    if task.z_d_along != "largest_axis":
        row["z_d_along"] = task.z_d_along
    row["wall_s"], row["cpu_s"] = watch.wall_s, watch.cpu_s
    return row
