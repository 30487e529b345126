"""The simulated Panda's reflex (non-strict mode): a refused command stops the arm, later commands are
ignored, and the next state read raises the robot's fault, as libfranka's readOnce does."""
import numpy as np
import pytest

from robot_bridge.errors import RobotFault
from robot_bridge.panda_model import load_panda
from robot_bridge.port import SimulatedPanda
from robot_bridge.records import JointCommand

PANDA = load_panda()


def test_a_refused_command_is_a_reflex_reported_at_the_next_read():
    robot = SimulatedPanda(PANDA, strict=False)
    q = np.array(PANDA.q_ready)
    robot.command(JointCommand(0, q, np.zeros(7), np.zeros(7)))
    assert robot.read_state().t_ns == 1_000_000 and robot.reflex is None
    robot.command(JointCommand(1_000_000, q + np.r_[0.0, 0.3, np.zeros(5)], np.zeros(7), np.zeros(7)))
    with pytest.raises(RobotFault, match="refused a command and stopped .reflex.: joint 2") as err:
        robot.read_state()
    assert err.value.errors == ("joint_motion_generator_acceleration_discontinuity",)
    for k in range(2, 10):  # in reflex: commands, even good ones, are ignored and not counted again
        robot.command(JointCommand(k * 1_000_000, q, np.zeros(7), np.zeros(7)))
    assert len(robot.faults) == 1
    with pytest.raises(RobotFault):
        robot.read_state()


def test_a_non_finite_command_names_the_position_error():
    robot = SimulatedPanda(PANDA, strict=False)
    robot.command(JointCommand(0, np.full(7, np.nan), np.zeros(7), np.zeros(7)))
    with pytest.raises(RobotFault, match="not a finite") as err:
        robot.read_state()
    assert err.value.errors == ("joint_motion_generator_position_limits_violation",)
