"""`task_time_ratio_lower_bound`: for a run that completed no cycle, a real lower bound of the task time
ratio (the first cycle cannot end before the run's end plus the segments still ahead at full speed)."""
from __future__ import annotations

import numpy as np
import pytest

from hrc_localizer.runtime.programs import (cycle_time_left_s, nominal_cycle_s, nominal_departures_s, program_for,
                                            waypoints_reached)
from robot_bridge.panda_model import load_panda

PANDA = load_panda()
CYCLE = program_for("task2").cycle_rad
MS_S = 1e-3


def test_the_nominal_cycle_leaves_its_waypoints_in_order_and_ends_with_the_cycle():
    departures = nominal_departures_s(PANDA, CYCLE)
    assert len(departures) == len(CYCLE) and departures[0] >= 0.0
    assert all(b - a > 0.5 for a, b in zip(departures, departures[1:]))  # every segment takes > 0.5 s
    assert departures[-1] == nominal_cycle_s(PANDA, CYCLE)


def test_waypoints_are_reached_in_order_only():
    at = lambda k, n: np.tile(CYCLE[k], (n, 1))  # noqa: E731
    assert waypoints_reached(CYCLE, at(0, 5)) == 1
    assert waypoints_reached(CYCLE, np.vstack([at(0, 3), at(1, 3), at(2, 3)])) == 3
    # waypoint 2 before waypoint 1 does not count: the arm has not been on segment 1 yet
    assert waypoints_reached(CYCLE, np.vstack([at(0, 3), at(2, 3), at(1, 3)])) == 2
    assert waypoints_reached(CYCLE, at(1, 5) + 0.05) == 0  # a lead-in that never got to the first waypoint


def test_an_arm_that_never_left_home_has_all_but_the_first_segment_ahead():
    left = cycle_time_left_s(PANDA, CYCLE, np.tile(CYCLE[0], (100, 1)))
    departures = nominal_departures_s(PANDA, CYCLE)
    assert left == departures[-1] - departures[1]
    assert cycle_time_left_s(PANDA, CYCLE, np.tile(CYCLE[1] + 0.05, (100, 1))) == nominal_cycle_s(PANDA, CYCLE)


def _headless(**options):
    from hrc_localizer.runtime.headless import run_headless
    from hrc_localizer.runtime.inputs import RunOptions, inputs_for
    traces: list = []
    # the bound needs cycles the arm completes: with the calibrated Z_d the task2 worker keeps the arm
    # stopped ~90 % of the time (docs/benchmark.md, near-field), so these runs use the estimator's own covariance
    options.setdefault("uncertainty", "none")
    summary = run_headless(inputs_for(RunOptions(**options)), traces)
    return summary, traces[0]


def test_a_run_stopped_the_whole_time_reports_a_bound_above_one():
    """The tag silent for the whole 3 s run: the arm never moved. The old definition (run time / nominal
    cycle) said 0.44, i.e. faster than without the worker."""
    summary, _trace = _headless(scenario="task2", duration_s=3, faults=("tag:0-3",))
    assert summary["stopped_fraction"] == 1.0 and summary["cycles_completed"] == 0
    nominal = summary["nominal_cycle_s"]
    departures = nominal_departures_s(PANDA, CYCLE)
    expected = (3.0 + nominal - departures[1]) / nominal
    assert summary["task_time_ratio"] is None
    assert summary["task_time_ratio_lower_bound"] == pytest.approx(expected, abs=2e-3)
    assert summary["task_time_ratio_lower_bound"] > 1.0 + 3.0 / nominal - 0.5


def test_the_bound_never_exceeds_what_the_first_cycle_took():
    """task2 with the tag silent 2-5 s: the arm stops, then completes one cycle (its end from the program's
    own count: task_time_ratio x nominal). Cut the run's joint trace anywhere before that cycle ended: the
    bound from the cut is never above the cycle's real time."""
    # wls, uncalibrated: it completes the cycle in 15.1 s of a 16 s run (stopped 34 %; 14 s sufficed before the
    # monitor was given the player's outlook); the recommended estimator, whose fused covariance admits the
    # network's shift, is stopped more and completes none (97 % calibrated)
    summary, trace = _headless(scenario="task2", duration_s=16, faults=("tag:2-5",), method="wls")
    assert summary["cycles_completed"] == 1 and summary["stopped_fraction"] > 0.2
    first_end_s = summary["task_time_ratio"] * summary["nominal_cycle_s"]
    t_s = np.asarray(trace.t_ns) / 1e9
    q = np.asarray(trace.q)
    cuts = np.arange(0.5, first_end_s - MS_S, 0.25)
    bounds = np.array([t + cycle_time_left_s(PANDA, CYCLE, q[t_s <= t]) for t in cuts])
    assert (bounds <= first_end_s + MS_S).all(), (bounds - first_end_s).max()
    # and informative: the run's stop shows (above the 6.8 s at full speed), and near the end of the cycle
    # the bound is within a second of the truth
    assert bounds[len(bounds) // 2] > summary["nominal_cycle_s"] + 2.0
    assert first_end_s - bounds[-1] < 1.0
