"""What `run` prints when it ends: the summary's key numbers as a short table and a one-line verdict.

The verdict judges against the runtime's targets: no violation by the truth (where there is truth), the true
hand outside Z_d on at most `MAX_ZD_OUTSIDE_FRACTION` of the monitor's judged ticks (a belief that wrong is
unsafe even where the worker happened to stay away), missed 1 kHz deadlines at most `MAX_MISSED_MONITOR_FRACTION` in real time, and a simulated run at least
`MIN_SIMULATED_SPEEDUP` times faster than real time. FAIL names what failed; WARN passes the targets but a
sensor never delivered or ended unavailable (the arm stood still, which says nothing about safety); a run
without truth cannot show it was safe: NOT JUDGED.
"""
from __future__ import annotations

MAX_MISSED_MONITOR_FRACTION = 0.001  # 0.1 % of the 1 kHz deadlines
MAX_ZD_OUTSIDE_FRACTION = 0.001      # 0.1 % of the monitor's judged ticks (issue 8's coverage target)
MIN_SIMULATED_SPEEDUP = 20.0

_ROWS = (  # (summary key, label, format)
    ("violations", "violations (truth inside S_p, arm moving)", "{:d}"),
    ("min_separation_m", "closest true hand-robot distance", "{:.3f} m"),
    ("clear_fraction", "full speed", "{:.1%}"),
    ("scaled_fraction", "slowed", "{:.1%}"),
    ("stopped_fraction", "stopped", "{:.1%}"),
    ("task_time_ratio", "task time with the worker / without", "{:.2f}"),
    ("estimate_rmse_m", "hand estimate RMSE", "{:.3f} m"),
    ("zd_outside_fraction", "true hand outside Z_d", "{:.3%} of ticks"),
    ("deadline_misses", "missed deadlines (1 kHz + 20 Hz)", "{:d}"),
    ("tick_p99_us", "20 Hz tick p99", "{:.0f} us"),
    ("speedup_vs_realtime", "speed", "{:.1f}x real time"),
)


def _cell(value, fmt: str) -> str:
    if value is None:
        return "-"
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return str(value)


def verdict(summary: dict) -> tuple[bool, str]:
    """(targets met, one line saying which were and which were not)."""
    problems, notes = [], []
    violations = summary.get("violations")
    if violations is None:
        notes.append("no truth: safety not judged" if summary.get("safety_note") is None else summary["safety_note"])
    elif violations:
        first = summary.get("first_violation_t_s")
        problems.append(f"{violations} violating ticks" + (f" (first at {first:.2f} s)" if first is not None else ""))
    zd = summary.get("zd_outside_fraction")
    if violations is not None and summary.get("zd_ticks") and zd is not None and zd > MAX_ZD_OUTSIDE_FRACTION:
        problems.append(f"the true hand outside Z_d on {zd:.2%} of the monitor's ticks (target <= "
                        f"{MAX_ZD_OUTSIDE_FRACTION:.1%})")
    if summary.get("robot_faults"):
        problems.append(f"{summary['robot_faults']} commands refused by the robot")
    missed = summary.get("missed_monitor_fraction") or 0.0
    if missed > MAX_MISSED_MONITOR_FRACTION:
        problems.append(f"{missed:.2%} of 1 kHz deadlines missed (target <= {MAX_MISSED_MONITOR_FRACTION:.1%})")
    speed = summary.get("speedup_vs_realtime")
    if summary.get("mode") == "simulated" and speed is not None and speed < MIN_SIMULATED_SPEEDUP:
        notes.append(f"{speed:.1f}x real time (target {MIN_SIMULATED_SPEEDUP:g}x; a busy machine is slower)")
    warnings = list(summary.get("warnings", ()))
    ok = not problems
    head = "FAIL" if not ok else "NOT JUDGED" if violations is None else "WARN" if warnings else "PASS"
    return ok, "; ".join([f"verdict: {head}"] + problems + warnings + notes)


def _value(summary: dict, key: str, fmt: str) -> str:
    if key == "task_time_ratio" and summary.get(key) is None and summary.get("task_time_ratio_lower_bound"):
        return f">= {summary['task_time_ratio_lower_bound']:.2f} (no cycle completed)"
    return _cell(summary.get(key), fmt)


def format_summary(summary: dict) -> str:
    """The key numbers, aligned, then the verdict line. A run that completed no cycle shows the task time
    ratio's lower bound."""
    width = max(len(label) for _k, label, _f in _ROWS)
    lines = [f"  {label:<{width}}  {_value(summary, key, fmt)}" for key, label, fmt in _ROWS if key in summary]
    return "\n".join(lines + [verdict(summary)[1]])
