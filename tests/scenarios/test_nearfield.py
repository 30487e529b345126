"""The near-field scenarios: each simulates, is deterministic and has its defining property, measured on the
simulator's truth and range labels against the robot's nominal cycle."""
import numpy as np
import pytest

import scenarios
from firmware_io.records import BaroSample, ImuSample, RangeFrame
from hrc_localizer.scenario_bridge import paper_cell_spec
from scenarios import config
from scenarios.robot_cycle import nominal_cycle
from scenarios.world import BODY, LOS

NEARFIELD = ("handover", "reach-in", "lunge", "occluded-approach", "dropout-near")
SWAY_TOLERANCE_M = 0.05  # the hand wanders ~1 cm and the stance jitters 2 cm on top of the scripted path


def _hand(r, t_s):
    """True tag position(s) at times t_s, interpolated from the 20 Hz truth."""
    t, p = r.truth[0] / 1e9, r.truth[1]
    t_s = np.atleast_1d(np.asarray(t_s, float))
    return np.stack([np.interp(t_s, t, p[:, i]) for i in range(3)], axis=1)


def _panda(r):
    from robot_bridge.panda_model import load_panda
    return load_panda(r.cell.robot_base_position_m, r.cell.robot_base_rpy_deg)


def _robot(r):
    rob = r.metadata["scenario_params"]["robot"]
    return nominal_cycle(_panda(r), rob["cycle_deg"], rob["start_s"])


def _key(records):
    return [(type(x).__name__, x.t_ns, repr(x)) for x in records]


def test_the_near_field_scenarios_are_listed():
    assert set(NEARFIELD) <= set(scenarios.list_scenarios())
    assert "shared-cell" not in scenarios.list_scenarios()  # the base file is not a scenario


@pytest.mark.parametrize("name", NEARFIELD)
def test_each_simulates_deterministically_with_the_tag_inside_the_room(run, name):
    a = run(name, 1)
    b = scenarios.simulate(name, 1, paper_cell_spec())
    assert _key(a.records) == _key(b.records)
    assert a.metadata["event"] == b.metadata["event"]
    lo, hi = a.cell.room_box()
    assert np.all(a.truth[1] >= lo) and np.all(a.truth[1] <= hi)
    assert not np.allclose(a.truth[1], run(name, 2).truth[1])


@pytest.mark.parametrize("name", NEARFIELD)
def test_each_runs_the_program_the_runtime_plays(name):
    """robot_programs.toml maps the scenario to a cycle whose waypoints are the scenario's [robot] copy, and
    the simulator's nominal cycle time is the runtime's."""
    from robot_bridge.panda_model import load_panda
    from hrc_localizer.runtime.programs import nominal_cycle_s, program_for

    scn = config.load_scenario(name)
    prog = program_for(name)
    assert prog.name == scn["robot"]["program"] and prog.kind == "cycle"
    assert np.allclose(prog.cycle_rad, np.deg2rad(scn["robot"]["cycle_deg"]), atol=1e-12)
    cell = paper_cell_spec()
    panda = load_panda(cell.robot_base_position_m, cell.robot_base_rpy_deg)
    assert nominal_cycle(panda, scn["robot"]["cycle_deg"], 0.0).cycle_s == pytest.approx(
        nominal_cycle_s(panda, prog.cycle_rad), abs=1e-9)


def test_the_nominal_arm_separation_is_robot_bridges(run):
    """The simulator's hand-to-capsule distance equals robot_bridge's SeparationQuery (the summary's metric)."""
    from robot_bridge.separation import SeparationQuery

    r = run("handover", 1)
    robot = _robot(r)
    query = SeparationQuery(_panda(r), 0.05, "capsules")
    rng = np.random.default_rng(0)
    t = rng.uniform(0.0, 20.0, 40)
    hands = _hand(r, t) + rng.normal(0.0, 0.3, (40, 3))
    mine = robot.separation_m(t, hands, 0.05)
    # robot_bridge at the interpolated joint angles; the simulator interpolates capsule end points (< 1 mm)
    ref = np.array([query.compute(q, h).distance_m for q, h in zip(robot.q(t), hands)])
    assert np.max(np.abs(mine - ref)) < 1e-3


def test_handover_brings_the_hand_to_0_3_0_5_m_of_the_end_effector(run):
    r = run("handover", 1)
    e = r.metadata["event"]
    robot = _robot(r)
    ee = robot.ee_m(e["arrive_s"])[0]
    assert np.allclose(ee, e["robot_point_m"])
    gap = np.linalg.norm(_hand(r, e["arrive_s"])[0] - ee)
    assert 0.3 <= gap <= 0.5
    # from the work (the arm at more than a metre), and back to it
    before = robot.separation_m([e["go_s"]], _hand(r, e["go_s"]), 0.05)[0]
    after = robot.separation_m([e["back_s"] + 0.5], _hand(r, e["back_s"] + 0.5), 0.05)[0]
    assert before > 1.0 and after > 1.0


def test_reach_in_passes_a_moving_link_into_the_shared_zone(run):
    r = run("reach-in", 1)
    e = r.metadata["event"]
    robot = _robot(r)
    target = np.array(e["target_m"])
    base = np.array(r.cell.robot_base_position_m)
    assert np.linalg.norm(target[:2] - base[:2]) < 0.855 * 0.6  # well inside the Panda's 0.855 m reach
    t = np.arange(e["approach_s"], e["leave_s"], 0.05)
    hand = _hand(r, t)
    a, b, radius, _ = robot.capsules(t)
    centre = (a + b) / 2
    speed = np.linalg.norm(np.gradient(centre, t, axis=0), axis=2)  # (T, M) link speeds, m/s
    from scenarios.los import segment_segment_distance
    gap = segment_segment_distance(hand[:, None], hand[:, None], a, b) - radius - 0.05
    moving = speed > 0.1
    assert np.any(moving & (gap < 0.3))       # the hand comes within 0.3 m of a link that is moving
    assert np.linalg.norm(_hand(r, e["arrive_s"])[0] - target) < SWAY_TOLERANCE_M


def test_lunge_runs_up_from_1_5_m_at_1_6_to_2_0_m_per_s(run):
    r = run("lunge", 1)
    e = r.metadata["event"]
    point = np.array(e["robot_point_m"])
    assert np.linalg.norm(_hand(r, e["approach_s"])[0] - point) == pytest.approx(1.5, abs=SWAY_TOLERANCE_M)
    t = np.arange(e["approach_s"], e["arrive_s"], 0.01)
    speed = np.linalg.norm(np.gradient(_hand(r, t), t, axis=0), axis=1)
    cruise = speed[speed > 0.8 * speed.max()]
    assert 1.6 <= np.median(cruise) <= 2.0 and speed.max() <= 2.0 + 0.05
    assert 1.6 <= e["cruise_speed_mps"] <= 2.0


def _last_half_metre_kinds(r):
    """Obstacle kinds (reports, anchors) of the range reports while the approaching hand is within 0.5 m of
    its target."""
    e, lab = r.metadata["event"], r.ranges
    t = lab.t_ns / 1e9
    on = (t >= e["approach_s"]) & (t <= e["arrive_s"])
    left = np.linalg.norm(_hand(r, t[on]) - np.array(e["target_m"]), axis=1)
    return lab.kind[np.flatnonzero(on)[left <= 0.5]]


def test_occluded_approach_is_body_blocked_over_its_last_half_metre(run):
    r = run("occluded-approach", 1)
    kind = _last_half_metre_kinds(r)
    assert len(kind) >= 10
    assert np.all((kind != LOS).sum(axis=1) >= 2)            # every report of the last 0.5 m: >= 2 anchors NLOS
    body_blocked = (kind == BODY).mean(axis=0)
    assert np.sum(body_blocked >= 0.9) >= 2                  # ... and two of them behind the worker's body
    # the walk itself starts out of the arm's reach: an approach, not a hover
    e = r.metadata["event"]
    assert _robot(r).separation_m([e["approach_s"]], _hand(r, e["approach_s"]), 0.05)[0] > 1.0


def test_occluded_approach_stays_occluded_over_drawn_runs():
    """The worker's drawn pose and approach direction keep the defining occlusion (faults left out)."""
    quiet = {"uwb__nlos_bursts": [], "uwb__anchor_outages": [], "radio__silent": []}
    for seed in range(8):
        overrides = {**scenarios.campaign.draw("occluded-approach", seed), **quiet}
        r = scenarios.simulate("occluded-approach", seed, paper_cell_spec(), **overrides)
        kind = _last_half_metre_kinds(r)
        assert np.mean((kind != LOS).sum(axis=1) >= 2) >= 0.9, seed


def test_dropout_near_silences_the_tag_for_0_3_s_at_0_6_m(run):
    r = run("dropout-near", 1)
    (window,) = r.metadata["event"]["silent"]
    start, end = window["start_s"], window["start_s"] + window["duration_s"]
    assert window["duration_s"] == pytest.approx(0.3)
    sep = _robot(r).separation_m([start], _hand(r, start), 0.05)[0]
    assert sep == pytest.approx(0.6, abs=0.02)

    def tag_times(kind):
        return np.array([x.t_ns / 1e9 for x in r.records
                         if isinstance(x, kind) and getattr(x, "location", "tag") == "tag"])
    for kind in (RangeFrame, ImuSample, BaroSample):
        ts = tag_times(kind)
        assert not np.any((ts >= start + 0.002) & (ts < end - 0.002))          # silent (jitter: 0.5 ms)
        assert np.any((ts > start - 0.1) & (ts < start)) and np.any((ts >= end) & (ts < end + 0.1))
    base = np.array([x.t_ns / 1e9 for x in r.records if isinstance(x, BaroSample) and x.location == "base"])
    assert np.any((base > start) & (base < end))                              # the base barometer talks on
    assert r.ranges.dropped[(r.ranges.t_ns / 1e9 >= start) & (r.ranges.t_ns / 1e9 < end)].all()


@pytest.mark.parametrize("name", NEARFIELD)
def test_the_worker_never_stands_in_the_robot_table(run, name):
    from scenarios.world import robot_table_box
    r = run(name, 1)
    e = r.metadata["event"]
    box = robot_table_box(r.cell, config.load_data("world")["robot_table"])
    for xy in (e["stance_from_m"], e["stance_at_target_m"]):
        inside = np.all(np.asarray(xy[:2]) > np.asarray(box["min_m"][:2]) - 0.2) and \
            np.all(np.asarray(xy[:2]) < np.asarray(box["max_m"][:2]) + 0.2)
        assert not inside


def test_an_event_before_the_run_or_a_bad_target_is_refused():
    with pytest.raises(ValueError, match="before the run"):
        scenarios.simulate("handover", 1, paper_cell_spec(), approach__cycle=0, approach__phase_s=0.5)
    with pytest.raises(ValueError, match="approach.target"):
        scenarios.simulate("handover", 1, paper_cell_spec(), approach__target="elbow")


def test_a_shorter_run_is_the_start_of_the_full_one(run):
    full, short = run("handover", 1), scenarios.simulate("handover", 1, paper_cell_spec(), duration_s=5.0)
    n = len(short.truth[0])
    assert np.array_equal(short.truth[1], full.truth[1][:n])  # the same motion (the noise streams differ in length)
    assert short.metadata["event"] == full.metadata["event"]


def test_a_near_field_scenario_follows_the_robot_to_another_cell():
    cell = scenarios.CellSpec(anchors=paper_cell_spec().anchors, robot_base_position_m=(-0.5, 0.2, 0.75),
                              robot_base_rpy_deg=(0.0, 0.0, 0.0))
    r = scenarios.simulate("handover", 1, cell)
    e = r.metadata["event"]
    assert 0.3 <= np.linalg.norm(_hand(r, e["arrive_s"])[0] - _robot(r).ee_m(e["arrive_s"])[0]) <= 0.5
