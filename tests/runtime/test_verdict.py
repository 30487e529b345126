"""The end-of-run verdict and the sensor-health warnings behind it."""
from __future__ import annotations

from hrc_localizer.runtime.health import health_warnings, sensor_health
from hrc_localizer.runtime.verdict import format_summary, verdict

GOOD = {"violations": 0, "min_separation_m": 1.2, "scaled_fraction": 0.1, "stopped_fraction": 0.02,
        "clear_fraction": 0.88, "deadline_misses": 0, "missed_monitor_fraction": 0.0, "mode": "simulated",
        "speedup_vs_realtime": 22.0, "robot_faults": 0, "warnings": []}


def test_a_clean_run_passes_and_prints_short_numbers():
    assert verdict(GOOD) == (True, "verdict: PASS")
    text = format_summary(GOOD)
    assert "1.200 m" in text and "88.0%" in text and "22.0x real time" in text
    assert "0.8800000" not in text


def test_violations_faults_and_missed_deadlines_fail_naming_each():
    ok, line = verdict({**GOOD, "violations": 3, "first_violation_t_s": 12.5, "robot_faults": 2,
                        "missed_monitor_fraction": 0.01})
    assert not ok and line.startswith("verdict: FAIL")
    assert "3 violating ticks (first at 12.50 s)" in line and "2 commands refused" in line and "1.00% of 1 kHz" in line


def test_a_run_whose_true_hand_left_z_d_too_often_fails_even_without_a_violation():
    at_limit = {**GOOD, "zd_ticks": 20000, "zd_outside_fraction": 0.001}
    assert verdict(at_limit) == (True, "verdict: PASS")
    ok, line = verdict({**at_limit, "zd_outside_fraction": 0.355})
    assert not ok and line.startswith("verdict: FAIL") and "the true hand outside Z_d on 35.50% of the monitor's ticks" in line
    assert "35.500% of ticks" in format_summary({**at_limit, "zd_outside_fraction": 0.355})
    assert verdict({**at_limit, "zd_ticks": 0, "zd_outside_fraction": 0.5})[0]  # nothing judged: nothing to fail


def test_no_truth_is_not_a_pass_and_warnings_are_not_hidden():
    assert verdict({**GOOD, "violations": None})[1].startswith("verdict: NOT JUDGED")
    ok, line = verdict({**GOOD, "warnings": ["uwb: never delivered (stale for the whole run)"]})
    assert ok and line.startswith("verdict: WARN") and "uwb: never delivered" in line


def test_a_stream_that_never_delivered_or_ended_stale_is_warned_about():
    states = [{"uwb": "stale", "imu": "ok", "baro_tag": "ok"}] * 3 + [{"uwb": "stale", "imu": "ok", "baro_tag": "stale"}]
    assert health_warnings(states) == ["baro_tag: stale for the last 1 localizer ticks of the run",
                                       "uwb: never delivered (stale for the whole run)"]
    assert sensor_health(states)["baro_tag"] == {"ok": 0.75, "stale": 0.25}
    assert health_warnings([{"uwb": "ok"}, {"uwb": "gap"}]) == []


def test_a_run_without_a_completed_cycle_shows_the_lower_bound_of_its_task_time():
    text = format_summary({**GOOD, "task_time_ratio": None, "task_time_ratio_lower_bound": 1.472})
    assert "task time with the worker / without" in text and ">= 1.47 (no cycle completed)" in text
    assert ">=" not in format_summary({**GOOD, "task_time_ratio": 1.31})
