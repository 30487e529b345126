"""The run's plot (`run` writes RUN.png; `replay --at T` the same panels around T), for a safety engineer.

Panels, top to bottom, sharing the loop time axis (seconds):

    separation    the hand-robot distance the monitor judged (from the estimate), the TRUE distance (the
                  simulator's hand against the recorded joint states, when the recording has truth and a
                  human) and the protective distance S_p the monitor required
    speed scale   the monitor's scale
    estimate      the estimate's 3D error against truth and its 1-sigma along its largest axis (log scale)
    input age     the age of the hand input the monitor judged, with its staleness budget (log scale)
    hand status   a band: ok / degraded / lost / no estimate yet

Slowed (0 < scale < 1) and stopped (scale 0) spans are shaded on every panel, recording gaps greyed.

What is drawn is what was recorded (only the true distance is computed, from recorded truth and joint
states). Where the monitor had no usable estimate of the hand (none yet, `lost`, or a hand observation it
refused: `NO_ESTIMATE_REASONS`) the distance and S_p are gaps, never a line: the recorded numbers there are
of a placeholder position (the anchors' centroid, a held last fix) and a covariance of 10 m.

The 1 kHz series are reduced to `PLOT_BINS` bins over the plotted span, keeping each bin's extremes that
matter for safety: the smallest distance, the largest S_p, the smallest scale, the largest input age.
The series preparation (`monitor_series`, `estimate_series`, `true_distance`, `spans`, `envelope`) is pure
and tested; `draw` only draws (matplotlib, imported lazily).
"""
from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrc_localizer.runtime import topics as T

NO_ESTIMATE = "none"  # hand status before the first estimate reached the monitor
LOST = "lost"
# the monitor's reasons for refusing the hand observation it had (robot_bridge.monitor): no estimate to judge
NO_ESTIMATE_REASONS = frozenset({"hand_missing", "hand_lost", "hand_timeout", "hand_time_invalid",
                                 "hand_status_unknown", "hand_position_invalid", "hand_covariance_invalid",
                                 "hand_covariance_not_psd"})
PLOT_BINS = 1500            # bins over the plotted span: about one per pixel column of the figure
# bins are at least one localizer period long: within a period the input age (and with it Z_d and S_p) rises
# as a sawtooth that only hides the envelope a reader needs
MIN_BIN_S = 0.05
LABEL_MIN_FRACTION = 0.08   # a stop spanning this fraction of the plot gets its reason written on it
TRUE_DISTANCE_STEP_S = 0.01  # the true distance is computed every 10 ms of loop time
STATUS_COLOURS = {"ok": "tab:green", "degraded": "tab:orange", LOST: "tab:red", NO_ESTIMATE: "0.6"}
SLOWED_COLOUR, STOPPED_COLOUR, GAP_COLOUR = "gold", "tab:red", "0.85"
SHADE_ALPHA = 0.18
TITLE_WIDTH = 150  # characters per title line (the verdict line can name several sensors)


@dataclass(frozen=True)
class MonitorSeries:
    """One entry per recorded monitor tick. t_s: loop time (s). distance_m, protective_m: the monitor's
    distance and S_p, NaN where it had no usable estimate (`has_estimate` False). scale: its speed scale.
    input_age_ms: the age of the hand input it judged (NaN without one). reason: the scale's reason.
    hand_status: the hand status in effect (the latest `/runtime/status` before the tick; `NO_ESTIMATE`
    before the first)."""

    t_s: np.ndarray
    distance_m: np.ndarray
    protective_m: np.ndarray
    scale: np.ndarray
    input_age_ms: np.ndarray
    reason: np.ndarray
    hand_status: np.ndarray
    has_estimate: np.ndarray


def _column(series, key) -> np.ndarray:
    return np.array([math.nan if m.get(key) is None else m[key] for _lt, m in series], dtype=float)


def _times_s(series) -> np.ndarray:
    return np.array([lt for lt, _m in series], dtype=np.int64) / 1e9


def status_at(t_s: np.ndarray, status_series) -> np.ndarray:
    """The hand status in effect at each monitor tick time: the latest `/runtime/status` logged at or
    before it (in a robot-paced run on the robot's time: its log time less `host_minus_tick_ns`)."""
    st_t = np.array([lt - m.get("host_minus_tick_ns", 0) for lt, m in status_series], dtype=np.int64) / 1e9
    words = np.array([NO_ESTIMATE] + [m["hand_status"] for _lt, m in status_series], dtype=object)
    return words[np.searchsorted(st_t, t_s, side="right")]


def monitor_series(series) -> MonitorSeries:
    """The monitor's ticks (`/safety/separation` and `/safety/scale`, logged together) with the ticks
    without a usable estimate masked (see module doc)."""
    sep, sc = series[T.SEPARATION], series[T.SCALE]
    n = min(len(sep), len(sc))
    sep, sc = sep[:n], sc[:n]
    t = _times_s(sep)
    status = status_at(t, series[T.STATUS])
    reasons = np.array([m["reason"] for _lt, m in sc], dtype=object)
    refused = np.isin(reasons, list(NO_ESTIMATE_REASONS)) if n else np.zeros(0, bool)
    usable = (status != NO_ESTIMATE) & (status != LOST) & ~refused
    masked = lambda x: np.where(usable, x, math.nan)  # noqa: E731 (one expression, used three times)
    return MonitorSeries(t, masked(_column(sep, "distance_m")), masked(_column(sep, "protective_distance_m")),
                         _column(sc, "scale"), masked(_column(sep, "input_age_ms")), reasons, status, usable)


@dataclass(frozen=True)
class EstimateSeries:
    """Per estimate: t_s; error_m, the 3D distance to the interpolated truth (NaN without truth);
    sigma_m, the square root of the covariance's largest eigenvalue. Both NaN for a `lost` estimate."""

    t_s: np.ndarray
    error_m: np.ndarray
    sigma_m: np.ndarray


def _truth_at(t_ns: np.ndarray, truth) -> np.ndarray:
    """Truth positions (N, 3) interpolated to t_ns; NaN outside the truth's span."""
    tt = np.array([m["t_ns"] for _lt, m in truth], dtype=np.int64)
    tp = np.array([m["p_m"] for _lt, m in truth], dtype=float).reshape(-1, 3)
    p = np.stack([np.interp(t_ns, tt, tp[:, i]) for i in range(3)], axis=1)
    p[(t_ns < tt[0]) | (t_ns > tt[-1])] = math.nan
    return p


def estimate_series(series) -> EstimateSeries:
    est = series[T.ESTIMATE]
    t_ns = np.array([m["t_ns"] for _lt, m in est], dtype=np.int64)
    p = np.array([[math.nan if v is None else v for v in m["p_m"]] for _lt, m in est], dtype=float).reshape(-1, 3)
    cov = np.array([[math.nan if v is None else v for v in m["cov_m2"]] for _lt, m in est],
                   dtype=float).reshape(-1, 3, 3)
    lost = np.array([m["status"] == LOST for _lt, m in est], dtype=bool)
    finite = np.isfinite(cov).all(axis=(1, 2))
    sigma = np.full(len(est), math.nan)
    if finite.any():
        sigma[finite] = np.sqrt(np.clip(np.linalg.eigvalsh(cov[finite])[:, -1], 0.0, None))
    error = (np.linalg.norm(p - _truth_at(t_ns, series[T.TRUTH]), axis=1) if series[T.TRUTH] and len(est)
             else np.full(len(est), math.nan))
    return EstimateSeries(t_ns / 1e9, np.where(lost, math.nan, error), np.where(lost, math.nan, sigma))


def true_distance(series, panda, hand_radius_m: float, step_s: float = TRUE_DISTANCE_STEP_S):
    """(t_s, distance_m): the TRUE hand sphere to the robot's capsules at the recorded joint states, every
    step_s of loop time inside the truth's span (empty without truth)."""
    from robot_bridge.separation import SeparationQuery
    joints, truth = series[T.JOINT_STATE], series[T.TRUTH]
    if not joints or not truth:
        return np.zeros(0), np.zeros(0)
    t_j = np.array([m["t_ns"] for _lt, m in joints], dtype=np.int64)
    keep = np.flatnonzero(np.diff(t_j // int(step_s * 1e9), prepend=-1) > 0)  # the first state of each step
    hand = _truth_at(t_j[keep], truth)
    inside = np.isfinite(hand).all(axis=1)
    query = SeparationQuery(panda, hand_radius_m, "capsules")
    d = [query.compute(np.asarray(joints[i][1]["q_rad"], dtype=float), h).distance_m
         for i, h in zip(keep[inside], hand[inside])]
    return t_j[keep[inside]] / 1e9, np.array(d, dtype=float)


def spans(t_s: np.ndarray, mask: np.ndarray, period_s: float, join_s: float = 0.0) -> list[tuple[float, float]]:
    """[(start, end)] of the runs of ticks where mask holds, each tick covering [t, t + period_s); runs
    closer than join_s are joined (a span the plot could not resolve anyway)."""
    out: list[list[float]] = []
    idx = np.flatnonzero(mask)
    if not len(idx):
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    for first, last in zip(np.r_[idx[0], idx[breaks + 1]], np.r_[idx[breaks], idx[-1]]):
        start, end = float(t_s[first]), float(t_s[last]) + period_s
        if out and start - out[-1][1] <= join_s:
            out[-1][1] = end
        else:
            out.append([start, end])
    return [(a, b) for a, b in out]


def dominant_reason(mon: MonitorSeries, start: float, end: float) -> str:
    """The scale's most frequent reason over the ticks in [start, end)."""
    words, counts = np.unique(mon.reason[(mon.t_s >= start) & (mon.t_s < end)].astype(str), return_counts=True)
    return str(words[np.argmax(counts)]) if len(words) else ""


def envelope(t_s: np.ndarray, y: np.ndarray, lo: float, hi: float, bins: int = PLOT_BINS):
    """(bin centres, min, max) of y over `bins` equal bins of [lo, hi], ignoring NaN (a bin with no finite
    value is NaN). Empty bins are left out, with a NaN row where the series jumps over them, so that a line
    is never drawn across data that is not there."""
    inside = (t_s >= lo) & (t_s <= hi)
    t, v = t_s[inside], y[inside]
    if not len(t) or hi <= lo:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    width = (hi - lo) / bins
    idx = np.minimum(((t - lo) / width).astype(np.int64), bins - 1)
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    used = idx[starts]
    with np.errstate(invalid="ignore"):
        low, high = np.fmin.reduceat(v, starts), np.fmax.reduceat(v, starts)
    centres = lo + (used + 0.5) * width
    jumps = np.flatnonzero(np.diff(used) > 1) + 1
    return (np.insert(centres, jumps, math.nan), np.insert(low, jumps, math.nan), np.insert(high, jumps, math.nan))


def _say_if_empty(ax, values, text: str) -> None:
    """A panel without a single finite value says why instead of showing empty axes."""
    if not np.isfinite(np.asarray(values, dtype=float)).any():
        ax.text(0.5, 0.3, text, transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.3")


@dataclass(frozen=True)
class _Span:
    """The plotted interval (s) and its resolution: `bins` envelope bins, spans closer than `join_s` joined."""

    lo: float
    hi: float
    bins: int
    join_s: float


def _separation_panel(ax, mon: MonitorSeries, true_t, true_d, span: _Span) -> None:
    tb, d_lo, _d_hi = envelope(mon.t_s, mon.distance_m, span.lo, span.hi, span.bins)
    _tb, _s_lo, sp_hi = envelope(mon.t_s, mon.protective_m, span.lo, span.hi, span.bins)
    ax.plot(tb, d_lo, lw=1, color="tab:blue", label="distance the monitor judged (estimate)")
    if len(true_d):
        ax.plot(true_t, true_d, lw=1, color="k", label="TRUE distance (from the recorded truth)")
    ax.plot(tb, sp_hi, lw=1, color="tab:purple", label="S_p (protective distance required)")
    shown = np.r_[d_lo, true_d]
    top = max(float(np.nanmax(shown)), 0.5) * 1.25 if np.isfinite(shown).any() else 2.0
    ax.set_ylim(0.0, top)
    ax.set_ylabel("m")
    _say_if_empty(ax, d_lo, "no distance: the monitor never had a usable estimate of the hand")
    ax.legend(loc="upper right", fontsize=8)
    if np.nanmax(np.r_[sp_hi, 0.0]) > top:
        ax.text(0.005, 0.97, "S_p above the axis where it leaves it", transform=ax.transAxes, fontsize=7,
                va="top", color="tab:purple")


def _scale_panel(ax, mon: MonitorSeries, stopped, span: _Span) -> None:
    tb, sc_lo, sc_hi = envelope(mon.t_s, mon.scale, span.lo, span.hi, span.bins)
    ax.fill_between(tb, sc_lo, sc_hi, color="k", alpha=0.25, lw=0, step="mid")
    ax.plot(tb, sc_lo, lw=1, color="k", drawstyle="steps-mid")
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("speed scale")
    for start, end in stopped:  # a stop wide enough to hold a word says why
        if end - start >= LABEL_MIN_FRACTION * (span.hi - span.lo) and span.lo <= (start + end) / 2 <= span.hi:
            ax.text((start + end) / 2, 0.5, dominant_reason(mon, start, end), fontsize=7, ha="center",
                    va="center", color="tab:red")


def _estimate_panel(ax, est: EstimateSeries) -> None:
    if np.isfinite(est.error_m).any():
        ax.plot(est.t_s, est.error_m, lw=1, color="tab:blue", label="3D error vs truth")
    ax.plot(est.t_s, est.sigma_m, lw=1, color="tab:orange", label="1-sigma, largest axis")
    ax.set_yscale("log")
    _say_if_empty(ax, est.sigma_m, "no estimate (none made, or every one lost)")
    ax.set_ylabel("estimate (m)")
    ax.legend(loc="upper right", fontsize=8)


def _age_panel(ax, mon: MonitorSeries, budget_ms: float | None, span: _Span) -> None:
    from matplotlib.ticker import FormatStrFormatter, NullFormatter
    tb, _a_lo, age_hi = envelope(mon.t_s, mon.input_age_ms, span.lo, span.hi, span.bins)
    ax.plot(tb, age_hi, lw=1, color="0.3", label="input age (largest in a bin)")
    if budget_ms is not None:
        ax.axhline(budget_ms, color="tab:red", lw=0.8, ls="--", label=f"budget {budget_ms:g} ms")
    if np.isfinite(age_hi).any():  # log: a silent port's seconds and the normal tens of ms on one axis
        ax.set_yscale("log")
        ax.set_ylim(1.0, max(float(np.nanmax(age_hi)), budget_ms or 0.0) * 2.0)
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_ylabel("input age (ms)")
    _say_if_empty(ax, age_hi, "no hand input the monitor could judge")
    ax.legend(loc="upper right", fontsize=8)


def _status_band(ax, mon: MonitorSeries, period_s: float, span: _Span) -> None:
    for word, colour in STATUS_COLOURS.items():
        runs = spans(mon.t_s, mon.hand_status == word, period_s)
        ax.broken_barh([(a, b - a) for a, b in runs], (0, 1), color=colour)
    ax.set_yticks([])
    ax.set_ylabel("hand", rotation=0, ha="right", va="center")
    ax.set_xlabel("loop time (s)")
    ax.set_xlim(span.lo, span.hi)


def _key(has_gaps: bool) -> list:
    from matplotlib.patches import Patch
    key = [Patch(color=SLOWED_COLOUR, alpha=0.5, label="slowed (0 < scale < 1)"),
           Patch(color=STOPPED_COLOUR, alpha=0.5, label="stopped (scale 0)")]
    key += [Patch(color=GAP_COLOUR, label="not recorded")] if has_gaps else []
    return key + [Patch(color=c, label=f"hand {w if w != NO_ESTIMATE else 'no estimate yet'}")
                  for w, c in STATUS_COLOURS.items()]


def _shade(ax, runs: list[tuple[float, float]], colour: str, alpha: float) -> None:
    """Full-height bands over [start, end) (s) in one collection: what `axvspan` draws one patch at a time
    (a 60 s run has hundreds of slowed spans: as patches they cost seconds of layout and drawing). The
    bands do not take part in autoscaling (the x limits are set, the y limits belong to the data)."""
    if runs:
        from matplotlib.collections import PolyCollection
        bands = [((a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)) for a, b in runs]
        ax.add_collection(PolyCollection(bands, transform=ax.get_xaxis_transform(), facecolors=colour, alpha=alpha,
                                         linewidths=0), autolim=False)


def draw(series, png, *, title: str, panda=None, hand_radius_m: float = 0.0, age_budget_ms: float | None = None,
         min_bin_s: float = MIN_BIN_S, t_lo: float | None = None, t_hi: float | None = None,
         mark: float | None = None) -> Path | None:
    """Draw the panels (module doc) over [t_lo, t_hi] (default: the whole run) into png. `panda`: the robot
    model for the true distance (None: not drawn, e.g. the arm scenarios, where the tag rides on the arm).
    None without matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    mon = monitor_series(series)
    if not len(mon.t_s):
        raise ValueError("the recording has no monitor ticks to plot")
    true_t, true_d = true_distance(series, panda, hand_radius_m) if panda is not None else (np.zeros(0),) * 2
    period = float(np.median(np.diff(mon.t_s))) if len(mon.t_s) > 1 else 1e-3
    lo = float(mon.t_s[0]) if t_lo is None else t_lo
    hi = float(mon.t_s[-1]) + period if t_hi is None else t_hi
    span = _Span(lo, hi, max(1, min(PLOT_BINS, int((hi - lo) / min_bin_s))), (hi - lo) / PLOT_BINS)
    slowed = spans(mon.t_s, (mon.scale > 0) & (mon.scale < 1), period, span.join_s)
    stopped = spans(mon.t_s, mon.scale <= 0, period, span.join_s)
    gaps = [(g["first_dropped_ns"] / 1e9, g["last_dropped_ns"] / 1e9) for _lt, g in series.get(T.LOG_GAP, ())]

    fig, ax = plt.subplots(5, 1, figsize=(11, 9.5), sharex=True,
                           gridspec_kw={"height_ratios": [3.2, 1.3, 1.8, 1.3, 0.45]})
    fig.suptitle("\n".join(textwrap.fill(line, TITLE_WIDTH) for line in title.splitlines()), fontsize=10,
                 ha="left", x=0.01)
    _separation_panel(ax[0], mon, true_t, true_d, span)
    _scale_panel(ax[1], mon, stopped, span)
    _estimate_panel(ax[2], estimate_series(series))
    _age_panel(ax[3], mon, age_budget_ms, span)
    _status_band(ax[4], mon, period, span)
    for a in ax[:-1]:
        for colour, runs in ((SLOWED_COLOUR, slowed), (STOPPED_COLOUR, stopped), (GAP_COLOUR, gaps)):
            _shade(a, runs, colour, 1.0 if colour == GAP_COLOUR else SHADE_ALPHA)
        if mark is not None:
            a.axvline(mark, color="k", lw=0.8, ls=":")
    handles = _key(bool(gaps))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.035, 1, 0.97))
    png = Path(png)
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png
