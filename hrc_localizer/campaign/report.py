"""DIR/report.md and its plots: per scenario and method (and per method over all its scenarios), violations
with the 95 % Clopper-Pearson upper bound on the per-run violation probability, contacts, the minimum true
separation and the margin to S_p, Z_d coverage, stop and slow fractions, stops, task time; the recommended
estimator beside wls.

Productivity is reported two ways. The task time ratio exists only for runs that completed a robot cycle
(few 20 s runs do). The mean speed scale exists for every run: the player advances the robot's path at the
scale, so a run at mean scale s does the work of s of its time at full speed (1/s is its time per nominal
second of work, up to the re-planning after a stop)."""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from hrc_localizer.campaign.stats import clopper_pearson_upper

CONFIDENCE = 0.95


def _mean(rows, key):
    v = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(v)) if v else None


def _pooled_zd(rows) -> float | None:
    n = sum(r.get("zd_ticks") or 0 for r in rows)
    if not n:
        return None
    return sum((r.get("zd_outside_fraction") or 0.0) * (r.get("zd_ticks") or 0) for r in rows) / n


def group_stats(rows: list[dict]) -> dict:
    """The numbers of one (scenario, method) group."""
    n = len(rows)
    viol = sum(1 for r in rows if (r.get("violations") or 0) > 0)
    contact = sum(1 for r in rows if (r.get("contacts") or 0) > 0)
    sep = np.array([r["min_separation_m"] for r in rows if r.get("min_separation_m") is not None])
    margin = np.array([r["min_margin_m"] for r in rows if r.get("min_margin_m") is not None])
    return {
        "runs": n, "runs_with_violation": viol, "violation_upper_95": clopper_pearson_upper(viol, n, CONFIDENCE),
        "runs_with_contact": contact, "contact_upper_95": clopper_pearson_upper(contact, n, CONFIDENCE),
        "min_separation_m": {"min": float(sep.min()) if len(sep) else None,
                             "p5": float(np.percentile(sep, 5)) if len(sep) else None,
                             "median": float(np.median(sep)) if len(sep) else None},
        "min_margin_m": {"min": float(margin.min()) if len(margin) else None,
                         "p5": float(np.percentile(margin, 5)) if len(margin) else None},
        "zd_outside_fraction": _pooled_zd(rows),
        "scaled_fraction": _mean(rows, "scaled_fraction"), "stopped_fraction": _mean(rows, "stopped_fraction"),
        "mean_scale": _mean(rows, "mean_scale"),
        "stops": _mean(rows, "stops"), "nuisance_stops": _mean(rows, "nuisance_stops"),
        "task_time_ratio": _mean(rows, "task_time_ratio"),
        "runs_with_ratio": sum(1 for r in rows if r.get("task_time_ratio") is not None),
        "ratio_lower_bound": _mean(rows, "task_time_ratio_lower_bound"),
        "estimate_rmse_m": _mean(rows, "estimate_rmse_m"),
        "robot_faults": sum(r.get("robot_faults") or 0 for r in rows),
    }


def grouped(rows: list[dict]) -> dict[tuple[str, str], list[dict]]:
    out: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        out[(r["scenario"], r["requested"])].append(r)
    return dict(sorted(out.items()))


def _f(v, fmt="{:.3f}"):
    return "-" if v is None else fmt.format(v)


def _ratio(g: dict) -> str:
    """The mean task time ratio and how many runs it is over: only a run that completed a cycle has one. A
    run that completed none has a lower bound on its ratio (the summary's `task_time_ratio_lower_bound`,
    in rows since 24 Dec 2026): their mean bounds the mean ratio of those runs from below."""
    text = (f"no cycle in {g['runs']} runs" if not g["runs_with_ratio"]
            else f"{g['task_time_ratio']:.2f} ({g['runs_with_ratio']} of {g['runs']} runs)")
    if g["ratio_lower_bound"] is not None:
        text += f"; {'those' if not g['runs_with_ratio'] else 'the others'} >= {g['ratio_lower_bound']:.2f}"
    return text


def write_report(directory: str | Path, rows: list[dict], info: dict) -> Path:
    """report.md (and plots when matplotlib is there); returns its path."""
    d = Path(directory)
    groups = {k: group_stats(v) for k, v in grouped(rows).items()}
    lines = ["# Safety campaign", "",
             f"{len(rows)} runs ({info.get('description', '')}). A **violation** is a monitor tick at which the "
             "robot moves (max |dq| > 1e-3 rad/s) while the TRUE hand (simulator truth) is closer to one of the "
             "robot's TRUE capsules than that capsule's protective separation S_p (its own approach speed and "
             "stop travel) for the robot's actual state with no position uncertainty; a **contact** is a moving tick with the true hand sphere touching a capsule. "
             f"Bounds: one-sided {CONFIDENCE:.0%} Clopper-Pearson upper bound on the per-run probability.", "",
             "| scenario | method | runs | runs with violation | P(violation) <= | contacts | min sep. min / p5 (m) "
             "| margin to S_p min / p5 (m) | Z_d outside | slowed | stopped | mean scale | stops | nuisance stops "
             "| task time ratio (runs that completed a cycle) | RMSE (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [_row(scn, method, g) for (scn, method), g in groups.items()]
    lines += [_row(label, method, g) for (label, method), g in pooled_groups(rows).items()]
    lines += ["", _side_by_side(groups), "", "## How it ran", ""]
    lines += [f"- {k}: {v}" for k, v in info.items()]
    plots = _plots(d, rows)
    if plots:
        lines += ["", "## Distributions", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    path = d / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def pooled_groups(rows: list[dict]) -> dict[tuple[str, str], dict]:
    """Per method over every scenario it ran in, where that is more than one: the per-run violation bound
    of the campaign as a whole (every scenario weighted by its number of runs)."""
    by_method: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_method[r["requested"]].append(r)
    out = {}
    for method, rs in sorted(by_method.items()):
        n_scenarios = len({r["scenario"] for r in rs})
        if n_scenarios > 1:
            out[(f"**all {n_scenarios} scenarios**", method)] = group_stats(rs)
    return out


def _row(label: str, method: str, g: dict) -> str:
    """One table row of a group's numbers (`group_stats`)."""
    return (f"| {label} | {method} | {g['runs']} | {g['runs_with_violation']} | {g['violation_upper_95']:.2e} "
            f"| {g['runs_with_contact']} | {_f(g['min_separation_m']['min'])} / {_f(g['min_separation_m']['p5'])} "
            f"| {_f(g['min_margin_m']['min'])} / {_f(g['min_margin_m']['p5'])} "
            f"| {_f(g['zd_outside_fraction'], '{:.3%}')} | {_f(g['scaled_fraction'], '{:.1%}')} "
            f"| {_f(g['stopped_fraction'], '{:.1%}')} | {_f(g['mean_scale'], '{:.3f}')} | {_f(g['stops'], '{:.1f}')} "
            f"| {_f(g['nuisance_stops'], '{:.1f}')} | {_ratio(g)} | {_f(g['estimate_rmse_m'])} |")


def _side_by_side(groups: dict) -> str:
    """Recommended vs wls on the same worlds: better localisation should buy productivity."""
    out = ["## Recommended vs wls (same worlds)", "",
           "| scenario | task time ratio recommended / wls | mean scale recommended / wls | stopped recommended / wls "
           "| P(violation) <= recommended / wls |",
           "|---|---|---|---|---|"]
    for scn in sorted({s for s, _m in groups}):
        r, w = groups.get((scn, "recommended")), groups.get((scn, "wls"))
        if r is None or w is None:
            continue
        out.append(f"| {scn} | {_ratio(r)} / {_ratio(w)} "
                   f"| {_f(r['mean_scale'], '{:.3f}')} / {_f(w['mean_scale'], '{:.3f}')} "
                   f"| {_f(r['stopped_fraction'], '{:.1%}')} / {_f(w['stopped_fraction'], '{:.1%}')} "
                   f"| {r['violation_upper_95']:.1e} / {w['violation_upper_95']:.1e} |")
    return "\n".join(out) if len(out) > 4 else ""


def _plots(d: Path, rows: list[dict]) -> list[Path]:
    """CDFs of the minimum true separation and of the margin to S_p, per scenario and method."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    out = []
    for key, title in (("min_separation_m", "minimum true hand-robot separation (m)"),
                       ("min_margin_m", "smallest true margin to S_p (m; < 0 = violation)")):
        fig, ax = plt.subplots(figsize=(7, 4))
        curves = 0
        for (scn, method), rs in grouped(rows).items():
            v = np.sort([r[key] for r in rs if r.get(key) is not None])
            if len(v):
                ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post", label=f"{scn} {method}")
                curves += 1
        if key == "min_margin_m":
            ax.axvline(0.0, color="red", lw=1)
        ax.set_xlabel(title)
        ax.set_ylabel("fraction of runs")
        ax.set_title(f"CDF over runs: {title}")
        ax.grid(alpha=0.3)
        if curves:
            ax.legend(fontsize=7)
        else:  # (no run has the value yet: a margin exists only where the arm moved)
            ax.text(0.5, 0.5, "no run has this value yet", transform=ax.transAxes, ha="center")
        fig.tight_layout()
        p = d / f"{key}_cdf.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)
    return out
