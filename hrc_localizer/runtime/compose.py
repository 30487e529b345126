"""The one place that builds a run's parts from its `RunSpec`: the estimator, the localizer stage, the
safety monitor with the robot program, the simulated robot port. `run` (session), the localizer process
and `replay` all build through here, so what a recording says is what runs.

Every builder takes the spec and returns new objects; nothing here reads a clock or keeps state.
"""
from __future__ import annotations

from typing import NamedTuple

from hrc_localizer.runtime.spec import RunSpec
from hrc_localizer.runtime.stages import Emit, LocalizerStage, MonitorStage


def build_estimator(spec: RunSpec, cell=None):
    """The run's estimator (`methods.build`: `InputError` if it is not the one the spec names)."""
    from hrc_localizer import methods
    return methods.build(spec.estimator, cell if cell is not None else spec.cell())


def build_localizer(spec: RunSpec, emit: Emit) -> LocalizerStage:
    """Parsers, watchdog, front end, estimator, integrity monitor and uncertainty calibration of the spec's
    cell and devices."""
    from hrc_localizer.integrity import IntegrityMonitor
    cell = spec.cell()
    return LocalizerStage(cell, build_estimator(spec, cell), spec.devices, spec.runtime, emit, spec.record_streams,
                          IntegrityMonitor(cell, spec.integrity), spec.uncertainty)


def build_panda(spec: RunSpec):
    """The Panda model at the cell's robot base pose (robot_bridge's default where the cell has no [robot]),
    within the spec's fraction of its joint limits."""
    from hrc_localizer.cell import RobotConfig
    from robot_bridge.panda_model import derated, load_panda
    robot = spec.cell().robot or RobotConfig()
    return derated(load_panda(robot.base_position_m, robot.base_rpy_deg), spec.robot_limit_fraction)


class MonitorParts(NamedTuple):
    """The 1 kHz side: the stage, the robot program it drives (None for a scripted arm) and the Panda model."""

    stage: MonitorStage
    program: object
    panda: object


def build_monitor(spec: RunSpec, emit: Emit) -> MonitorParts:
    """The safety monitor (one speed-scale authority) and, for a waypoint cycle, the program it scales."""
    from robot_bridge.monitor import SafetyMonitor
    from hrc_localizer.runtime.programs import CyclicProgram
    panda = build_panda(spec)
    program = CyclicProgram(panda, spec.program.cycle_rad, start_q_rad=spec.robot_start_q_rad) if spec.apply_scale else None
    stage = MonitorStage(SafetyMonitor(panda, spec.ssm, spec.monitor), program, emit, spec.runtime.monitor_motion)
    return MonitorParts(stage, program, panda)


class Pipeline(NamedTuple):
    """Both stages of a run (replay drives them from a recording's inputs)."""

    localizer: LocalizerStage
    monitor: MonitorParts


def build_pipeline(spec: RunSpec, emit: Emit) -> Pipeline:
    return Pipeline(build_localizer(spec, emit), build_monitor(spec, emit))


def build_robot(spec: RunSpec, parts: MonitorParts, clock, joints=None):
    """The robot port of a run on the simulated Panda following the program's cycle (the scale applied), or,
    for the arm scenarios, the scripted arm replaying `joints` (t_s, q_rad). (A real robot's port is made by
    the composition root of `run`, which connects it.)"""
    from hrc_localizer.runtime.programs import ScriptedPanda
    from hrc_localizer.runtime.robot import SimRobotPort
    period = spec.runtime.monitor_period_ns
    if spec.apply_scale:
        return SimRobotPort(parts.panda, spec.program.cycle_rad[0], clock, period)
    if joints is None:
        raise ValueError(f"program {spec.program.name!r} is scripted but the run has no joint trajectory")
    return ScriptedPanda(*joints, t0_ns=clock.now_ns(), cycle_ns=period)
