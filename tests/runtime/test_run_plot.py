"""The run plot's data (not its pixels): ticks without a usable estimate are gaps, the envelopes keep the
safety-relevant extremes and never bridge missing data, the true distance is the summary's."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.run_plot import (NO_ESTIMATE, envelope, estimate_series, monitor_series, spans,
                                            status_at, true_distance)

MS = 1_000_000


def _series(n_ticks=50, statuses=((5, "ok"), (20, "lost"), (30, "ok")), refused_at=(40,)):
    """A synthetic recording: monitor ticks every ms with distance 1 m, S_p 0.8 m, and hand statuses."""
    sep = [(k * MS, {"t_ns": k * MS, "distance_m": 1.0, "protective_distance_m": 0.8, "input_age_ms": 3.0})
           for k in range(n_ticks)]
    scale = [(k * MS, {"t_ns": k * MS, "scale": 1.0, "reason": "hand_timeout" if k in refused_at else "clear"})
             for k in range(n_ticks)]
    status = [(k * MS, {"t_ns": k * MS, "hand_status": word}) for k, word in statuses]
    return {T.SEPARATION: sep, T.SCALE: scale, T.STATUS: status, T.ESTIMATE: [], T.TRUTH: [], T.JOINT_STATE: []}


def test_ticks_without_a_usable_estimate_have_no_distance_and_no_s_p():
    mon = monitor_series(_series())
    no_estimate = np.zeros(50, bool)
    no_estimate[:5] = True     # before the first estimate reached the monitor
    no_estimate[20:30] = True  # the hand was lost
    no_estimate[40] = True     # the monitor refused the observation it had (too old)
    assert np.array_equal(np.isnan(mon.distance_m), no_estimate)
    assert np.array_equal(np.isnan(mon.protective_m), no_estimate)
    assert np.array_equal(np.isnan(mon.input_age_ms), no_estimate)
    assert not np.isnan(mon.scale).any()  # the scale is always drawn
    assert list(mon.hand_status[[0, 4, 5, 20, 29, 30]]) == [NO_ESTIMATE, NO_ESTIMATE, "ok", "lost", "lost", "ok"]


def test_a_hand_that_never_existed_has_no_distance_at_all():
    mon = monitor_series(_series(statuses=((5, "lost"),)))
    assert np.isnan(mon.distance_m).all() and not mon.has_estimate.any()


def test_status_in_effect_is_the_latest_logged_at_or_before_the_tick():
    status = [(10, {"hand_status": "ok"}), (20, {"hand_status": "degraded"})]
    assert list(status_at(np.array([5, 10, 15, 20, 99]) / 1e9, status)) == [NO_ESTIMATE, "ok", "ok", "degraded",
                                                                           "degraded"]
    robot_paced = [(12, {"hand_status": "ok", "host_minus_tick_ns": 4})]  # logged on the host's clock
    assert list(status_at(np.array([7, 8]) / 1e9, robot_paced)) == [NO_ESTIMATE, "ok"]


def test_envelope_keeps_extremes_and_breaks_lines_over_missing_data():
    t = np.r_[np.arange(0, 10), np.arange(20, 30)] * 0.1  # nothing recorded in [1.0, 2.0)
    y = np.arange(20, dtype=float)
    y[3] = math.nan
    centres, low, high = envelope(t, y, 0.0, 3.0, bins=15)  # bins of 0.2 s: two ticks each
    assert np.isnan(centres).sum() == 1  # one break where the data jumps over empty bins
    gap = int(np.flatnonzero(np.isnan(centres))[0])
    assert np.isnan(low[gap]) and np.isnan(high[gap])
    assert (low[0], high[0]) == (0.0, 1.0) and (low[1], high[1]) == (2.0, 2.0)  # the NaN tick ignored
    all_nan = envelope(np.arange(4) * 0.1, np.full(4, math.nan), 0.0, 0.4, bins=2)
    assert np.isnan(all_nan[1]).all()


def test_spans_cover_whole_ticks_and_join_close_runs():
    t = np.arange(10) * 1e-3
    mask = np.array([0, 1, 1, 0, 1, 0, 0, 0, 1, 1], bool)
    ms = lambda runs: [(round(a * 1e3, 6), round(b * 1e3, 6)) for a, b in runs]  # noqa: E731
    assert ms(spans(t, mask, 1e-3)) == [(1, 3), (4, 5), (8, 10)]
    assert ms(spans(t, mask, 1e-3, join_s=1.5e-3)) == [(1, 5), (8, 10)]
    assert spans(t, np.zeros(10, bool), 1e-3) == []


def test_lost_estimates_have_no_error_or_sigma():
    est = [(k * 50 * MS, {"t_ns": k * 50 * MS, "p_m": [0.1 * k, 0.0, 1.0], "status": status,
                          "cov_m2": [0.04, 0, 0, 0, 0.01, 0, 0, 0, 0.01]})
           for k, status in enumerate(["ok", "lost", "degraded"])]
    truth = [(0, {"t_ns": 0, "p_m": [0.0, 0.0, 1.0]}), (100 * MS, {"t_ns": 100 * MS, "p_m": [0.0, 0.3, 1.0]})]
    out = estimate_series({T.ESTIMATE: est, T.TRUTH: truth})
    assert out.error_m[0] == pytest.approx(0.0) and math.isnan(out.error_m[1])
    assert out.error_m[2] == pytest.approx(math.hypot(0.2, 0.3))
    assert out.sigma_m[0] == pytest.approx(0.2) and math.isnan(out.sigma_m[1])


def test_a_silent_tag_on_a_real_recording(task1_fault_run):
    """task1 with the tag silent 4-6 s: no distance while the hand is lost, a distance before; the true
    distance is the summary's (its minimum over 10 ms samples within 2 cm of the summary's 1 kHz one)."""
    from hrc_localizer.runtime.compose import build_panda
    from hrc_localizer.runtime.incident import load_series
    rec, summary = task1_fault_run
    info, series = load_series(rec, {T.SEPARATION, T.SCALE, T.STATUS, T.TRUTH, T.JOINT_STATE})
    mon = monitor_series(series)
    lost = mon.hand_status == "lost"
    assert lost.any() and np.isnan(mon.distance_m[lost]).all()
    assert 4.0 < mon.t_s[lost][0] < 4.3 and mon.t_s[lost][-1] < 6.5
    assert np.isfinite(mon.distance_m[(mon.t_s > 2.0) & (mon.t_s < 4.0)]).all()
    spec = info.run_spec()
    t, d = true_distance(series, build_panda(spec), spec.monitor.hand_radius_m)
    assert len(t) > 600 and np.isfinite(d).all()
    assert summary["min_separation_m"] <= d.min() <= summary["min_separation_m"] + 0.02


def test_run_writes_the_overview_plot_titled_with_the_verdict(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from hrc_localizer.runtime.incident import plot_title
    from hrc_localizer.runtime.recording import read_messages
    from tests.runtime.conftest import run_cli
    rec = tmp_path / "r.mcap"
    assert run_cli("run", "--scenario", "task2", "--duration", 2, "--fault", "tag:0-2", "--out", rec,
                   "--no-scene") == 0
    assert "plot:      " + str(rec.with_suffix(".png")) in capsys.readouterr().err
    assert rec.with_suffix(".png").stat().st_size > 20_000
    info, _ = read_messages(rec, {T.SCALE})
    title = plot_title(info, "verdict: WARN; uwb: never delivered")
    assert title.startswith("task2 seed 1, faults tag:0-2 | method recommended") and "verdict: WARN" in title
