import numpy as np
import pytest

import scenarios
from hrc_localizer.scenario_bridge import paper_cell_spec

DRILL = ("task1", "task2", "task3")


@pytest.mark.parametrize("name", DRILL + ("arm1", "arm2", "arm3"))
def test_tag_stays_inside_the_room(run, name):
    r = run(name, 1)
    lo, hi = r.cell.room_box()
    p = r.truth[1]
    assert np.all(p >= lo) and np.all(p <= hi)


@pytest.mark.parametrize("name", DRILL)
def test_hand_motion_is_smooth_and_human(run, name):
    r = run(name, 2)
    t = r.truth[0] / 1e9
    p = r.truth[1]
    v = np.gradient(p, t, axis=0)
    a = np.gradient(v, t, axis=0)
    speed = np.linalg.norm(v, axis=1)
    assert speed.max() < 1.5            # a careful reach with a drill, m/s
    assert np.linalg.norm(a, axis=1).max() < 10.0
    assert speed.mean() > 0.05          # but it does move


def test_task1_keeps_the_hand_height_and_moves_along_x(run):
    p = run("task1", 1).truth[1]
    assert np.ptp(p[:, 2]) < 0.1
    assert np.ptp(p[:, 0]) > 0.5
    assert np.ptp(p[:, 0]) > 4 * np.ptp(p[:, 1])


def test_task3_raises_the_tool_along_z_above_the_anchors(run):
    p = run("task3", 1).truth[1]
    assert np.ptp(p[:, 2]) > 0.8
    assert p[:, 2].max() > 1.914 + 0.2
    assert np.ptp(p[:, 2]) > 4 * max(np.ptp(p[:, 0]), np.ptp(p[:, 1]))


def test_durations_are_those_of_a_recorded_run(run):
    for name in DRILL:
        t = run(name, 1).truth[0]
        assert 40.0 <= (t[-1] - t[0]) / 1e9 <= 90.0


def test_a_small_custom_cell_keeps_everything_inside_its_room():
    cell = scenarios.CellSpec(anchors={"n1": (-1.5, -1.2, 2.2), "n2": (1.5, -1.2, 2.3), "n3": (1.5, 1.2, 2.2),
                                       "n4": (-1.5, 1.2, 2.4), "n5": (0.0, 0.0, 2.5)},
                              base_height_m=2.2, robot_base_position_m=(0.5, 0.3, 0.8), name="small")
    lo, hi = cell.room_box()
    for name in DRILL:
        r = scenarios.simulate(name, 1, cell)
        assert np.all(r.truth[1] >= lo) and np.all(r.truth[1] <= hi)
        assert r.ranges.anchor_ids == ("n1", "n2", "n3", "n4", "n5")
        frames = [x for x in r.records if type(x).__name__ == "RangeFrame"]
        assert set().union(*(f.ranges_m.keys() for f in frames)) == {"n1", "n2", "n3", "n4", "n5"}


def test_a_cell_without_base_barometer_gets_no_base_samples():
    paper = paper_cell_spec()
    cell = scenarios.CellSpec(anchors=paper.anchors, base_height_m=None)
    r = scenarios.simulate("task2", 1, cell, duration_s=5.0)
    assert {x.location for x in r.records if type(x).__name__ == "BaroSample"} == {"tag"}


def test_cell_spec_validation():
    with pytest.raises(ValueError, match="at least 3"):
        scenarios.CellSpec(anchors={"a": (0, 0, 2), "b": (1, 0, 2)})
    with pytest.raises(ValueError, match="finite"):
        scenarios.CellSpec(anchors={"a": (0, 0, 2), "b": (1, 0, 2), "c": (float("nan"), 1, 2)})


def test_the_cruise_profile_runs_at_constant_speed_between_smooth_ramps():
    from scenarios.trajectories import cruise_profile
    tau = np.linspace(0.0, 1.0, 100001)
    for ramp in (0.1, 0.25, 0.5):
        s = cruise_profile(tau, ramp)
        v = np.gradient(s, tau)
        a = np.gradient(v, tau)
        assert s[0] == 0.0 and s[-1] == pytest.approx(1.0, abs=1e-12)
        assert np.all(np.diff(s) >= -1e-15)
        middle = (tau > ramp + 0.01) & (tau < 1.0 - ramp - 0.01)
        if middle.any():
            assert np.allclose(v[middle], 1.0 / (1.0 - ramp), rtol=1e-6)
        assert v.max() <= 1.0 / (1.0 - ramp) + 1e-6 and abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
        assert np.abs(np.diff(a)).max() < 1.0  # no acceleration step (an IMU would see a spike)


def test_a_path_with_cruise_segments_leaves_minimum_jerk_segments_alone():
    from scenarios.trajectories import PiecewiseMinJerk
    args = (np.array([0.0, 1.0]), np.array([1.0, 2.0]), np.array([[0.0, 0, 0], [1.0, 0, 0]]),
            np.array([[1.0, 0, 0], [3.0, 0, 0]]))
    t = np.linspace(0.0, 3.0, 301)
    plain = PiecewiseMinJerk(*args)(t)
    mixed = PiecewiseMinJerk(*args, ramp=np.array([0.0, 0.2]))(t)
    assert np.array_equal(plain[t < 1.0], mixed[t < 1.0])
    assert not np.allclose(plain[t > 1.2], mixed[t > 1.2])
    assert mixed[-1, 0] == pytest.approx(3.0)
