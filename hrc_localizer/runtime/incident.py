"""Incident view: what the system knew at time T (`replay RUN.mcap --at T`), and the run overview plot.

Everything comes from the recording as it was logged (nothing is re-computed): the latest sensor samples
consumed by T and their ages, the estimate and covariance, the watchdog states, the separation, S_p and
the speed scale with its reason, and the integrity checks that failed or widened the covariance. The plot
around T and the run's overview plot are `run_plot`'s panels (separation with the true distance, scale,
estimate error, input age, hand status; slowed and stopped spans shaded), titled with the run's scenario,
seed, method and verdict.

A T outside the recording (before its first or after its last log time, or after the point where a damaged
recording became unreadable) is a `ValueError` naming the span that was read. A T inside a recording gap
(`/runtime/log_gap`) says so first: the data there was not recorded, and what follows is the last state
recorded before T.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hrc_localizer.errors import InputError
from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.recording import cyclic_gc_paused, read_messages

_SERIES = {T.ESTIMATE, T.SEPARATION, T.SCALE, T.TRUTH, T.STATUS, T.UWB, T.BARO_TAG, T.BARO_BASE, T.IMU, T.LOG_GAP,
           T.JOINT_STATE, T.INTEGRITY}


def load_series(path, topics=_SERIES):
    """(RecordingInfo, {topic: [(log_time_ns, msg), ...]}) in file order."""
    with cyclic_gc_paused():
        info, msgs = read_messages(path, set(topics))
        out: dict[str, list] = {t: [] for t in topics}
        for tp, lt, _pt, m in msgs:
            out[tp].append((lt, m))
    return info, out


def _latest(series, t_ns):
    best = None
    for lt, m in series:
        if lt > t_ns:
            break
        best = (lt, m)
    return best


def _fmt(x, unit="", nd=3):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}{unit}"


def report_at(path, t_s: float) -> tuple[str, object, dict]:
    """A text report of the system state at loop time t_s (seconds), the RecordingInfo and the loaded series."""
    info, s = load_series(path)
    t = int(round(t_s * 1e9))
    _check_inside(info, t_s, t)
    lines = [f"{path} at t = {t_s:.3f} s" + (" (recording truncated: read up to the last flush)" if info.truncated else "")]
    if info.corrupt:
        lines.append(f"recording DAMAGED, read only up to the damage: {info.corrupt}")
    for _lt, g in s[T.LOG_GAP]:
        missing = T.gap_topics_at(g, t)
        if missing:
            lines.append(f"NOT RECORDED: t = {t_s:.3f} s is inside a recording gap ({g['first_dropped_ns'] / 1e9:.3f} "
                         f"to {g['last_dropped_ns'] / 1e9:.3f} s: {g['dropped_total']} log records dropped while the "
                         f"writer was behind; missing at t: {', '.join(missing)}); below is the last state "
                         "recorded before it")
    lines.append("inputs consumed by then (value, age at T):")
    for tp in (T.UWB, T.BARO_TAG, T.BARO_BASE, T.IMU):
        last = _latest(s[tp], t)
        if last is None:
            lines.append(f"  {tp:20s} none")
            continue
        _lt, m = last
        age = (t - int(m["t_ns"])) / 1e6
        if tp == T.UWB:
            val = ", ".join(f"{k} {_fmt(v, ' m')}" for k, v in m["ranges_m"].items())
        elif tp == T.IMU:
            val = "acc " + ", ".join(_fmt(v, nd=2) for v in m["acc_mps2"]) + " m/s^2"
        else:
            val = f"{_fmt(m['pressure_pa'], ' Pa', 2)}"
        lines.append(f"  {tp:20s} {val}   (age {age:.1f} ms)")
    st = _latest(s[T.STATUS], t)
    if st:
        m = st[1]
        lines.append("sensor health: " + ", ".join(f"{k} {v['state']}" + (f" ({v['detail']})" if v['detail'] else "")
                                                  for k, v in m["sensors"].items()) + f"; hand status {m['hand_status']}")
    e = _latest(s[T.ESTIMATE], t)
    if e:
        m = e[1]
        cov = np.array([np.nan if v is None else v for v in m["cov_m2"]]).reshape(3, 3)
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        lines.append(f"estimate at {m['t_ns'] / 1e9:.3f} s ({m['method']}, {m['status']}{', ' + m['reason'] if m.get('reason') else ''}): "
                     f"p = [{', '.join(_fmt(v) for v in m['p_m'])}] m, sd = [{', '.join(_fmt(v) for v in sd)}] m, "
                     f"newest range age {_fmt(m.get('age_ms'), ' ms', 1)}")
        lines.append("  covariance (m^2): " + "; ".join(", ".join(f"{v:.2e}" for v in row) for row in cov))
    ig = _latest(s[T.INTEGRITY], t)
    if ig:
        lines.append(_integrity_line(ig[1]))
    tr = _latest(s[T.TRUTH], t)
    if tr and e:
        err = np.linalg.norm(np.array(e[1]["p_m"], float) - np.array(tr[1]["p_m"], float))
        lines.append(f"truth: p = [{', '.join(_fmt(v) for v in tr[1]['p_m'])}] m (estimate error {err:.3f} m)")
    sp = _latest(s[T.SEPARATION], t)
    sc = _latest(s[T.SCALE], t)
    if sp:
        m = sp[1]
        lines.append(f"separation at {m['t_ns'] / 1e9:.3f} s: distance {_fmt(m['distance_m'], ' m')}, S_p {_fmt(m['protective_distance_m'], ' m')} "
                     f"(Z_d {_fmt(m.get('z_d_m'), ' m')}, approach {_fmt(m.get('approach_speed_mps'), ' m/s')}, "
                     f"stop {_fmt(m.get('stop_time_s'), ' s')}), closest link {m['closest_link'] or 'n/a'}, "
                     f"input age {_fmt(m['input_age_ms'], ' ms', 1)}")
    if sc:
        lines.append(f"speed scale: {sc[1]['scale']:.3f}, reason {sc[1]['reason']}")
    return "\n".join(lines), info, s


def _integrity_line(m: dict) -> str:
    """The integrity monitor's word at its tick: the checks that failed, with statistic and limit, and those
    that passed but widened the z variance."""
    failed = [f"{name} {_fmt(c['value'])} {c['unit']} (limit {_fmt(c['limit'])}, {c['status']})"
              for name, c in m["checks"].items() if c["status"] != "ok"]
    widened = [f"{name} z sd +{math.sqrt(c['z_var_add_m2']):.3f} m ({c['reason']})"
               for name, c in m["checks"].items() if c.get("z_var_add_m2")]
    words = ([f"failed: {'; '.join(failed)}"] if failed else ["every check passed"]) + (
        [f"widened: {'; '.join(widened)}"] if widened else [])
    return f"integrity at {m['t_ns'] / 1e9:.3f} s: {m['status']}; " + "; ".join(words)


def _check_inside(info, t_s: float, t_ns: int) -> None:
    """A T the recording cannot speak about is an error, not a report of stale values."""
    if info.first_log_time_ns is None:
        raise ValueError("the recording has no messages (metadata only): nothing to show at any time")
    if not info.first_log_time_ns <= t_ns <= info.last_log_time_ns:
        where = "before the recording starts" if t_ns < info.first_log_time_ns else "after the last data read"
        why = " (the rest is damaged)" if info.corrupt and t_ns > info.last_log_time_ns else ""
        raise ValueError(f"t = {t_s:g} s is {where}{why}: the recording holds {info.span()}")


def plot_title(info, verdict: str | None = None, around_s: float | None = None) -> str:
    """What the plot shows: scenario (or log, or live) with seed and faults, method, mode and robot, and the
    run's verdict (`run`) or the time looked at (`replay --at`)."""
    try:
        spec = info.run_spec()
    except InputError:
        spec = None
    if spec is None:
        what = f"{info.parts[0].name if info.parts else 'recording'} (no run spec)"
    else:
        what = " ".join(str(x) for x in (spec.scenario or "run", "" if spec.seed is None else f"seed {spec.seed}") if x)
        what += f", faults {', '.join(spec.faults)}" if spec.faults else ""
        what += f" | method {spec.estimator.requested} ({spec.estimator.method}) | {spec.mode}, robot {spec.robot}"
    tail = f"around t = {around_s:g} s" if around_s is not None else (verdict or "")
    return what + ("\n" + tail if tail else "")


def plot(info, series, png, title: str, t_lo: float | None = None, t_hi: float | None = None,
         mark: float | None = None) -> Path | None:
    """The run's panels (`run_plot`) over [t_lo, t_hi] (s), with the true distance when the recording has
    truth and a human (not the arm scenarios). None without matplotlib."""
    from hrc_localizer.runtime.compose import build_panda
    from hrc_localizer.runtime.run_plot import MIN_BIN_S, draw
    try:
        spec = info.run_spec()
    except InputError:
        spec = None
    human = spec is not None and spec.apply_scale and bool(series.get(T.TRUTH))
    return draw(series, png, title=title, panda=build_panda(spec) if human else None,
                hand_radius_m=spec.monitor.hand_radius_m if spec else 0.0,
                age_budget_ms=spec.monitor.hand_age_budget_ns / 1e6 if spec else None,
                min_bin_s=spec.runtime.localizer_period_ns / 1e9 if spec else MIN_BIN_S,
                t_lo=t_lo, t_hi=t_hi, mark=mark)


def overview_plot(path, png, verdict: str | None = None) -> Path | None:
    """The whole run (written next to the recording by `run`), titled with its verdict line."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return None
    info, s = load_series(path, {T.ESTIMATE, T.SEPARATION, T.SCALE, T.TRUTH, T.STATUS, T.JOINT_STATE, T.LOG_GAP})
    return plot(info, s, png, plot_title(info, verdict))


def incident(path, t_s: float, png=None, window_s: float = 5.0) -> tuple[str, Path | None]:
    """Text report at t_s and the plot of [t_s - window_s, t_s + window_s] (default RUN-at-T.png)."""
    text, info, s = report_at(path, t_s)
    png = Path(png) if png else Path(path).with_name(f"{Path(path).stem}-at-{t_s:g}s.png")
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return text, None
    return text, plot(info, s, png, plot_title(info, around_s=t_s), t_s - window_s, t_s + window_s, mark=t_s)
