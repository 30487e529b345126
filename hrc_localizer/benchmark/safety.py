"""The `near-field` benchmark suite: task1-3 and the five near-field scenarios, plain and with the
campaign's faults, through the headless runtime (`safety_runs`), the recommended estimator beside wls on
held-out seeds. Per scenario class and method: Z_d coverage (the fraction of monitor ticks with the true
hand outside Z_d, pooled over the runs' ticks), stops, nuisance stops, violations and contacts (against the
truth), scaled and stopped fractions, task_time_ratio -> results.json and table.md.

    from hrc_localizer.benchmark.safety import run_safety
    out = run_safety(seeds=[101, 102, 103], out_dir="out/near-field")
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

from hrc_localizer.benchmark.safety_runs import SCENARIOS, VARIANTS, execute, plan_runs

SUITE = "near-field"
METHODS = ("recommended", "wls")
ZD_TARGET = 0.001  # the monitor's 99.9 %: at most 0.1 % of ticks with the true hand outside Z_d
ROW_KEYS = ("violations", "contacts", "min_separation_m", "min_margin_m", "scaled_fraction", "stopped_fraction",
            "task_time_ratio", "cycles_completed", "estimate_rmse_m", "zd_ticks", "zd_outside_fraction", "zd_worst",
            "stops", "stops_by_reason", "nuisance_stops", "robot_faults", "method")


def run_rows(seeds: Sequence[int], methods: Sequence[str] = METHODS, scenarios: Sequence[str] = SCENARIOS,
             variants: Sequence[str] = VARIANTS, uncertainty: str | None = None, progress: bool = True) -> list[dict]:
    """One row per run: its summary's `ROW_KEYS`, the class (`scenario`: e.g. `lunge+faults`), the method
    asked for (`requested`), the seed."""
    from hrc_localizer.benchmark.progress import Progress
    runs = plan_runs(scenarios, seeds, methods, variants)
    rows = []
    with Progress(len(runs), SUITE, enabled=progress) as bar:
        for run in runs:
            summary = execute(run, uncertainty)
            row = {"scenario": run.group, "requested": run.method, "seed": run.seed, "variant": run.variant}
            row.update({k: summary.get(k) for k in ROW_KEYS})
            rows.append(row)
            bar.update(f"{run.group} seed {run.seed} {run.method}")
    return rows


def class_stats(rows: list[dict]) -> dict[str, dict[str, dict]]:
    """{class: {method: numbers}}: the campaign's per-group numbers plus total violating ticks and stops."""
    from hrc_localizer.campaign.report import group_stats, grouped
    out: dict[str, dict[str, dict]] = {}
    for (group, method), members in grouped(rows).items():
        stats = group_stats(members)
        stats["violations"] = sum(r.get("violations") or 0 for r in members)
        stats["contacts"] = sum(r.get("contacts") or 0 for r in members)
        stats["stops_total"] = sum(r.get("stops") or 0 for r in members)
        stats["nuisance_stops_total"] = sum(r.get("nuisance_stops") or 0 for r in members)
        stats["zd_ticks"] = sum(r.get("zd_ticks") or 0 for r in members)
        worst = [r["zd_worst"] for r in members if r.get("zd_worst")]
        stats["zd_worst"] = max(worst, key=lambda w: w["error_m"] - w["z_d_m"]) if worst else None
        out.setdefault(group, {})[method] = stats
    return out


def targets(stats: dict[str, dict[str, dict]]) -> list[dict]:
    """Per class: the recommended estimator's Z_d coverage at most `ZD_TARGET`; every method 0 violations."""
    out = []
    for group, by_method in stats.items():
        rec = by_method.get("recommended")
        if rec is not None:
            f = rec["zd_outside_fraction"]
            out.append({"target": f"{group}: recommended Z_d outside <= {ZD_TARGET:.1%} of ticks", "value": f,
                        "pass": None if f is None else f <= ZD_TARGET})
        for method, s in by_method.items():
            out.append({"target": f"{group}: {method} 0 violations", "value": s["violations"],
                        "pass": s["violations"] == 0})
    return out


def _f(v, fmt: str) -> str:
    return "-" if v is None else fmt.format(v)


def table_lines(stats: dict[str, dict[str, dict]], calibration: dict[str, str]) -> list[str]:
    """table.md: one row per class and method."""
    lines = ["| class | method | runs | Z_d outside | worst error / Z_d (m) | violations | contacts | stops "
             "| nuisance stops | scaled | stopped | task_time_ratio | RMSE (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for group, by_method in stats.items():
        for method, s in by_method.items():
            w = s["zd_worst"]
            worst = "-" if w is None else f"{w['error_m']:.2f} / {w['z_d_m']:.2f}"
            lines.append(f"| {group} | {method} | {s['runs']} | {_f(s['zd_outside_fraction'], '{:.3%}')} | {worst} "
                         f"| {s['violations']} | {s['contacts']} | {s['stops_total']} | {s['nuisance_stops_total']} "
                         f"| {_f(s['scaled_fraction'], '{:.1%}')} | {_f(s['stopped_fraction'], '{:.1%}')} "
                         f"| {_f(s['task_time_ratio'], '{:.3f}')} | {_f(s['estimate_rmse_m'], '{:.3f}')} |")
    lines += ["", "Uncertainty calibration: " + "; ".join(f"{m}: {c}" for m, c in sorted(calibration.items()))]
    return lines


def run_safety(seeds: Sequence[int], out_dir: str | Path, methods: Sequence[str] = METHODS,
               scenarios: Sequence[str] = SCENARIOS, uncertainty: str | None = None, progress: bool = True,
               command: str = "") -> dict:
    """Run the suite and write DIR/results.json and DIR/table.md; {"paths", "stats", "targets", "rows"}."""
    from hrc_localizer.benchmark.report import git_state, json_safe, versions
    from hrc_localizer.benchmark.safety_runs import DURATION_S
    rows = run_rows(seeds, methods, scenarios, uncertainty=uncertainty, progress=progress)
    stats = class_stats(rows)
    checks = targets(stats)
    calibration = _calibrations(methods, uncertainty)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = {"suite": SUITE, "seeds": list(seeds), "methods": list(methods), "scenarios": list(scenarios),
               "variants": list(VARIANTS), "duration_s": DURATION_S, "uncertainty": calibration,
               "command": command, "versions": versions(), "git": git_state(), "classes": stats,
               "targets": checks, "runs": rows}
    paths = {"results": out / "results.json", "table": out / "table.md"}
    paths["results"].write_text(json.dumps(json_safe(results), indent=1, sort_keys=True) + "\n", encoding="utf-8")
    head = [f"# {SUITE}: seeds {', '.join(map(str, seeds))}, {DURATION_S:g} s runs", "", f"`{command}`", ""]
    paths["table"].write_text("\n".join(head + table_lines(stats, calibration)) + "\n", encoding="utf-8")
    return {"paths": paths, "stats": stats, "targets": checks, "rows": rows}


def calibration_seeds(uncertainty: str | None = None) -> set[int]:
    """The seeds the calibration file (None: the shipped one; "none": no file) was fitted on, by its
    provenance: reporting Z_d coverage on them would not be held out."""
    from hrc_localizer.methods import UNCALIBRATED_CHOICE
    from hrc_localizer.uncertainty import load_calibration
    if uncertainty == UNCALIBRATED_CHOICE:
        return set()
    loaded = load_calibration() if uncertainty is None else load_calibration(uncertainty)
    return {int(s) for prov in loaded.provenance.values() for s in prov.get("seeds", [])}


def _calibrations(methods: Sequence[str], uncertainty: str | None) -> dict[str, str]:
    """{method: "factor F, floor X mm (source)"} as the runs used them (the paper-lab cell's estimators)."""
    import scenarios
    from hrc_localizer import methods as m
    from hrc_localizer.cell import load_cell
    cell = load_cell(scenarios.default_cell_path())
    out = {}
    for method in methods:
        cal = m.uncertainty(m.resolve(None if method == "recommended" else method, cell), uncertainty)
        out[method] = f"factor {cal.factor:g}, floor {cal.floor_m * 1000:.1f} mm ({cal.source})"
    return out
