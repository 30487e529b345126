"""Figures: `errors.png` (box plots of the per-tick 3D error per run and method, like the paper's
Fig. 11, with *** over methods whose Wilcoxon p against Geo-LSTM is < 0.005) and `trajectories.png`
(truth and each method, x/y/z in metres against time in seconds, for one unit).
matplotlib is imported lazily; without it `PlotsUnavailable` says how to install it."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hrc_localizer.benchmark.report import DISPLAY, SIGNIFICANT_P
from hrc_localizer.benchmark.runner import BenchmarkRun


class PlotsUnavailable(RuntimeError):
    pass


def _plt():
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotsUnavailable("matplotlib is not installed: pip install 'hrc-localizer[plots]' "
                               "(results.json and table.md were written)") from None
    return plt


def _group_errors(run: BenchmarkRun, keys, method: str) -> np.ndarray | None:
    by = {(u.scenario, u.seed): u for u in run.units}
    tr = [by[tuple(k)].traces.get(method) for k in keys if tuple(k) in by]
    if not tr or any(t is None for t in tr):
        return None
    return np.concatenate([t.err3_m for t in tr])


def plot_errors(run: BenchmarkRun, scores: dict, path: str | Path) -> Path:
    plt = _plt()
    runs = scores["runs"]
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 4.2), sharey=True, squeeze=False)
    panels = []
    for (label, keys), r in zip(run.groups, runs):
        names, data, stars = [], [], []
        for m in run.methods:
            e = _group_errors(run, keys, m)
            if e is None or len(e) == 0:
                continue
            names.append(DISPLAY.get(m, m))
            data.append(e)
            p = r["metrics"].get(m, {}).get("ranksum_p_vs_geo-lstm")
            stars.append("***" if p is not None and p < SIGNIFICANT_P else "")
        panels.append((label, names, data, stars))
    # one shared y scale: up to the largest P95 whisker of any panel, stars just above it
    top = max((float(np.percentile(d, 95)) for _, _, data, _ in panels for d in data), default=1.0)
    for ax, (label, names, data, stars) in zip(axes[0], panels):
        if data:
            ax.boxplot(data, showfliers=False, whis=(5, 95))
            ax.set_xticks(range(1, len(names) + 1), names, rotation=45, ha="right")
        for i, s in enumerate(stars):
            if s:
                ax.text(i + 1, top * 1.03, s, ha="center", va="bottom", fontsize=9)
        ax.set_ylim(0, top * 1.12)
        ax.set_title(label, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("3D error (m); whiskers P5-P95")
    fig.suptitle(f"{run.suite.name}: per-tick 3D error (*** Wilcoxon p < 0.005 vs Geo-LSTM)", fontsize=11)
    return _save(plt, fig, path)


def _save(plt, fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_trajectories(run: BenchmarkRun, path: str | Path, unit_index: int = 0) -> Path:
    plt = _plt()
    u = run.units[unit_index]
    t0 = u.truth_t_ns[0] if len(u.truth_t_ns) else 0
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for k, ax in enumerate(axes):
        ax.plot((u.truth_t_ns - t0) / 1e9, u.truth_p_m[:, k], color="k", lw=2.0, label="truth")
        for m, tr in u.traces.items():
            ax.plot((tr.t_ns - t0) / 1e9, tr.p_m[:, k], lw=0.9, alpha=0.8, label=DISPLAY.get(m, m))
        ax.set_ylabel(f"{'xyz'[k]} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=4, fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{run.suite.name}: {u.scenario}, seed {u.seed}: truth vs methods", fontsize=11)
    return _save(plt, fig, path)
