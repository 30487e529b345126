"""The fraction of the Panda's joint limits a run plans within (`[robot] limit_fraction`): read from the cell,
1 for the simulated Panda and 0.9 for a real one by default, carried by the run spec (version 8; older
recordings replay with the full limits they used), and applied to every limit the run plans with."""
import dataclasses
import json

import numpy as np
import pytest

from hrc_localizer.cell import parse_cell
from hrc_localizer.errors import InputError
from hrc_localizer.runtime import compose
from hrc_localizer.runtime.inputs import RunOptions, inputs_for, robot_limit_fraction
from hrc_localizer.runtime.spec import SPEC_RECORD, RunSpec
from robot_bridge.errors import RobotBridgeError
from robot_bridge.panda_model import REAL_ROBOT_LIMIT_FRACTION, derated, load_panda
from robot_bridge.stopping import StopPlanner
from tests.hrc_localizer import synth as S

ROBOT = "[robot]\nbase_position_m = [0.7, 0.6, 0.75]\n"


def test_the_cell_says_how_far_below_the_limits_the_robot_is_planned():
    cell = parse_cell(S.PAPER_CELL_TOML + ROBOT + "limit_fraction = 0.8\n")
    assert cell.robot.limit_fraction == 0.8
    assert parse_cell(cell.to_toml()).robot.limit_fraction == 0.8  # written back
    plain = parse_cell(S.PAPER_CELL_TOML + ROBOT)
    assert plain.robot.limit_fraction is None and "limit_fraction" not in plain.to_toml()
    assert robot_limit_fraction(plain, "sim") == 1.0
    assert robot_limit_fraction(plain, "franka") == REAL_ROBOT_LIMIT_FRACTION == 0.9
    assert robot_limit_fraction(cell, "franka") == robot_limit_fraction(cell, "sim") == 0.8


@pytest.mark.parametrize("value", ["0.0", "1.5", "-0.9", '"0.9"', "true"])
def test_a_limit_fraction_outside_0_1_is_refused_naming_the_key(value):
    with pytest.raises(InputError, match=r"key 'robot.limit_fraction'"):
        parse_cell(S.PAPER_CELL_TOML + ROBOT + f"limit_fraction = {value}\n")


def test_derated_scales_the_joint_rate_limits_only_and_every_stop_follows():
    panda = load_panda()
    slow = derated(panda, 0.9)
    assert derated(panda, 1.0) is panda and slow.limit_fraction == 0.9
    for name in ("v_max", "a_max", "j_max"):
        assert np.array_equal(getattr(slow, name), getattr(panda, name) * 0.9)
    assert np.array_equal(slow.q_min, panda.q_min) and slow.model is panda.model and slow._data is not panda._data
    q, dq = panda.q_ready, np.full(7, 1.0)
    full_stop, slow_stop = StopPlanner(panda).simulate(q, dq, np.zeros(7)), StopPlanner(slow).simulate(q, dq, np.zeros(7))
    assert slow_stop.duration_s > full_stop.duration_s  # S_p assumes the longer stop the robot then plays
    for bad in (0.0, 1.01, float("nan")):
        with pytest.raises(RobotBridgeError):
            derated(panda, bad)


def test_the_spec_carries_the_fraction_and_older_recordings_replay_at_the_full_limits():
    spec = inputs_for(RunOptions(scenario="lunge", seed=3, method="wls", duration_s=1.0, plot=False)).spec
    assert spec.robot_limit_fraction == 1.0 and compose.build_panda(spec).limit_fraction == 1.0
    slow = dataclasses.replace(spec, robot_limit_fraction=0.9)
    back = RunSpec.from_metadata(slow.to_metadata())
    assert back.robot_limit_fraction == 0.9
    assert np.array_equal(compose.build_panda(back).a_max, load_panda(*_pose(spec)).a_max * 0.9)
    meta = slow.to_metadata()
    d = json.loads(meta[SPEC_RECORD]["json"])
    del d["robot_limit_fraction"]
    d["version"] = 7
    meta[SPEC_RECORD] = {"version": "7", "json": json.dumps(d)}
    assert RunSpec.from_metadata(meta).robot_limit_fraction == 1.0


def _pose(spec):
    robot = spec.cell().robot
    return robot.base_position_m, robot.base_rpy_deg
