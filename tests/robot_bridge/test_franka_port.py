"""The real Panda adapter against a fake pylibfranka that follows the documented API (fake_pylibfranka.py),
and on real hardware only with HRC_FRANKA_IP set (a Panda in FCI mode on the network)."""

import os
import time

import numpy as np
import pytest

from robot_bridge.errors import RobotBridgeError, RobotFault
from robot_bridge.franka_port import FrankaPort, error_names
from robot_bridge.port import RobotPort
from robot_bridge.records import JointCommand
from tests.robot_bridge import fake_pylibfranka as fake

FRANKA_IP = os.environ.get("HRC_FRANKA_IP")
IP = "172.16.0.2"
MS = 1_000_000


@pytest.fixture
def arm():
    panda = fake.FakePanda()
    fake.NETWORK[IP] = panda
    yield panda
    fake.NETWORK.pop(IP, None)


def port_on(arm, interface="position", **kw) -> FrankaPort:
    # the loop's clock is the robot's packet clock: the robot paces the loop
    return FrankaPort(IP, arm.clock, interface, library=fake, **kw).connect()


def hold_still(port, cycles: int) -> list[int]:
    """Answer `cycles` packets with the measured pose; the states' time stamps."""
    stamps = []
    for _ in range(cycles):
        js = port.read_state()
        stamps.append(js.t_ns)
        port.command(JointCommand(js.t_ns, js.q_rad, np.zeros(7), np.zeros(7)))
    return stamps


def sine_command(t_ns, q0, interface):
    """Joint 4 swings 0.2 (1 - cos(2 pi t)) rad: starts at rest, within the Panda's velocity and
    acceleration limits (1.26 rad/s, 7.9 rad/s^2)."""
    w, t = 2 * np.pi, t_ns * 1e-9
    q = q0 + np.r_[0, 0, 0, 0.2 * (1 - np.cos(w * t)), 0, 0, 0]
    dq = np.r_[0, 0, 0, 0.2 * w * np.sin(w * t), 0, 0, 0]
    return JointCommand(t_ns, q, dq, np.zeros(7))


def test_adapter_satisfies_the_port_protocol_and_needs_connect(arm):
    port = FrankaPort("192.0.2.1", arm.clock, library=fake)  # TEST-NET address: nothing is opened here
    assert isinstance(port, RobotPort)
    with pytest.raises(RobotBridgeError, match="not connected"):
        port.read_state()


def test_bad_construction_is_refused(arm):
    with pytest.raises(RobotBridgeError, match="interface must be one of position, velocity"):
        FrankaPort(IP, arm.clock, "torque", library=fake)
    with pytest.raises(RobotBridgeError, match="clock"):
        FrankaPort(IP, object(), library=fake)


def test_unreachable_robot_is_a_one_line_error(arm):
    with pytest.raises(RobotBridgeError, match=r"cannot start position control of the Panda at 10\.0\.0\.9: NetworkException"):
        FrankaPort("10.0.0.9", arm.clock, library=fake).connect()


def test_states_are_stamped_on_the_injected_clock_not_the_monotonic_one(arm, monkeypatch):
    monkeypatch.setattr(time, "monotonic_ns", lambda: pytest.fail("FrankaPort read the monotonic clock"))
    stamps = hold_still(port_on(arm), 5)
    assert stamps == [1 * MS, 2 * MS, 3 * MS, 4 * MS, 5 * MS]  # loop time from 0, one robot packet apart


@pytest.mark.parametrize("interface", ["position", "velocity"])
def test_commands_are_forwarded_unchanged_and_the_arm_follows(arm, interface):
    port = port_on(arm, interface)
    first = port.read_state()
    q0, t0 = first.q_rad, first.t_ns
    sent = []
    port.command(JointCommand(t0, q0, np.zeros(7), np.zeros(7)))
    for _ in range(300):
        js = port.read_state()
        cmd = sine_command(js.t_ns - t0, q0, interface)
        port.command(cmd)
        sent.append(cmd.q_rad if interface == "position" else cmd.dq_radps)
    got = [v for kind, v in arm.commands[1:]]
    assert all(kind == interface for kind, _ in arm.commands)
    assert all(np.array_equal(a, b) for a, b in zip(got, sent)) and len(got) == len(sent)  # bit for bit
    js = port.read_state()
    want = sent[-1] if interface == "position" else q0 + np.sum(sent, axis=0) * 1e-3
    assert np.allclose(js.q_rad, want, atol=1e-12)  # the fake tracks perfectly one cycle later
    assert js.ddq_radps2 is not None and js.ddq_radps2.shape == (7,)


def test_a_reflex_mid_run_is_a_robot_fault_with_the_librarys_message(arm):
    arm.inject(40, "reflex")
    port = port_on(arm)
    with pytest.raises(RobotFault, match=r'the Panda stopped the motion: ControlException: .*reflex.*"cartesian_reflex"') as exc:
        hold_still(port, 100)
    assert arm.cycle == 40 and "libfranka" in exc.value.message


def test_a_communication_error_mid_run_is_a_robot_fault(arm):
    arm.inject(250, "network")
    port = port_on(arm)
    with pytest.raises(RobotFault, match="communication with the Panda failed: NetworkException: libfranka: UDP receive: Timeout"):
        hold_still(port, 1000)
    assert arm.cycle == 250
    port.close()  # stop() fails on a dead link: kept, not raised over the fault
    assert port.stop_error is not None and "NetworkException" in port.stop_error and not port.connected


def test_an_error_flag_in_the_state_is_a_robot_fault_even_without_an_exception(arm):
    arm.inject(3, "state_error")
    port = port_on(arm)
    with pytest.raises(RobotFault, match="the Panda reports errors: power_limit_violation") as exc:
        hold_still(port, 5)
    assert exc.value.errors == ("power_limit_violation",)


def test_a_jump_the_robot_refuses_is_a_robot_fault(arm):
    port = port_on(arm)
    js = port.read_state()
    port.command(JointCommand(js.t_ns, js.q_rad + np.r_[0.05, np.zeros(6)], np.zeros(7), np.zeros(7)))
    with pytest.raises(RobotFault, match="joint_motion_generator_velocity_limits_violation"):
        port.read_state()


def test_read_and_command_alternate(arm):
    port = port_on(arm)
    js = port.read_state()
    port.command(JointCommand(js.t_ns, js.q_rad, np.zeros(7), np.zeros(7)))
    with pytest.raises(RobotBridgeError, match="must answer a read_state"):
        port.command(JointCommand(js.t_ns, js.q_rad, np.zeros(7), np.zeros(7)))


def test_missed_packets_are_counted_from_the_robots_duration(arm):
    arm.late[3] = 2  # the loop answered the third packet 2 cycles late
    port = port_on(arm)
    stamps = hold_still(port, 4)
    assert port.missed_packets == 2 and stamps == [1 * MS, 2 * MS, 5 * MS, 6 * MS]


def test_close_stops_the_robot_and_is_idempotent(arm):
    with port_on(arm, "velocity") as port:
        hold_still(port, 1)
    assert arm.stop_calls == 1 and arm.mode == fake.RobotMode.Idle and not port.connected
    port.close()
    assert arm.stop_calls == 1 and port.stop_error is None


def test_a_robot_left_in_error_needs_recovery_to_start(arm):
    arm.errors = fake.Errors("joint_reflex")
    with pytest.raises(RobotBridgeError, match="cannot start position control .* error state"):
        port_on(arm)
    port = port_on(arm, recover_errors=True)  # automatic_error_recovery() first
    assert port.connected and not arm.errors


def test_error_names_of_both_string_forms():
    assert error_names(fake.Errors()) == ()
    assert error_names(fake.Errors("joint_reflex", "cartesian_reflex")) == ("joint_reflex", "cartesian_reflex")

    class Bracketed:  # libfranka's C++ form
        def __bool__(self):
            return True

        def __str__(self):
            return '["joint_reflex", "power_limit_violation"]'

    assert error_names(Bracketed()) == ("joint_reflex", "power_limit_violation")


@pytest.mark.parametrize("interface", ["position", "velocity"])
def test_the_monitor_sees_fresh_states_in_a_closed_loop(arm, interface):
    """Monitor + player + port on the robot's packet clock: never `robot_state_stale`, the arm follows the
    player (the velocity interface integrates dq: its position stays within 1 mrad of the player's)."""
    from robot_bridge.monitor import SafetyMonitor
    from robot_bridge.panda_model import load_panda
    from robot_bridge.records import HandObservation
    from robot_bridge.trajectory import TrajectoryPlayer

    panda = load_panda()
    arm.q_d = np.array(panda.q_ready, dtype=float)
    port = port_on(arm, interface)
    monitor = SafetyMonitor(panda)
    player = TrajectoryPlayer(panda, [panda.q_ready, panda.q_ready + np.r_[0.6, 0.2, 0, 0.3, 0, 0, 0], panda.q_ready])
    reasons = set()
    for _ in range(1500):
        js = port.read_state()
        hand = HandObservation(js.t_ns, [2.5, 0.0, 0.5], np.eye(3) * 0.03 ** 2)
        decision, _ = monitor.tick(js.t_ns, hand, js, player.nominal_velocity_radps())
        reasons.add(decision.reason)
        cmd = player.step(js.t_ns, decision)
        port.command(cmd)
    assert "robot_state_stale" not in reasons and "clear" in reasons
    final = port.read_state().q_rad
    assert np.abs(final - panda.q_ready).max() > 0.05  # the arm moved
    assert np.abs(final - cmd.q_rad).max() < 1e-3
    port.close()


@pytest.mark.skipif(FRANKA_IP is None, reason="hardware test skipped: set HRC_FRANKA_IP to a Panda's FCI address")
def test_real_panda_holds_still_for_one_second():
    from robot_bridge.panda_model import load_panda

    class LoopTime:  # loop time from 0 on the monotonic clock, as the runtime's loop clock
        origin = time.monotonic_ns()

        def now_ns(self):
            return time.monotonic_ns() - self.origin

    panda = load_panda()
    with FrankaPort(FRANKA_IP, LoopTime()) as port:
        first = port.read_state()
        assert panda.within_limits(first.q_rad, 0.01)
        port.command(JointCommand(first.t_ns, first.q_rad, 0 * first.q_rad, 0 * first.q_rad, "hold"))
        for _ in range(1000):  # command the measured start pose: the arm must not move
            js = port.read_state()
            port.command(JointCommand(js.t_ns, first.q_rad, 0 * first.q_rad, 0 * first.q_rad, "hold"))
        assert abs(port.read_state().q_rad - first.q_rad).max() < 1e-3
