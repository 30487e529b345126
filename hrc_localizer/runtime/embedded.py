"""The localizer and the safety monitor for an integrator's own control loop (docs/embedding.md).

    safety = EmbeddedSafety.from_cell_file("cell.toml")
    safety.feed(t_ns, record)                       # every parsed sensor record, as it arrives
    hand = safety.localize(t_ns)                    # at 20 Hz: the hand observation the monitor judges
    decision = safety.monitor(t_ns, joint_state, nominal_dq)   # at 1 kHz: the speed scale and its reason

The parts are the ones `run` uses, built by `compose` from a `RunSpec` (the same estimator, watchdog, front
end and hand-observation policy, the same monitor), so behaviour in an integrator's loop is the behaviour
the recordings and tests show. Time is the caller's: every call takes `t_ns` (integer nanoseconds on one
monotonic time base shared with the records' and joint states' stamps). `emit(topic, log_time_ns,
publish_time_ns, msg)`, when given, receives every message `run` would record (e.g. a
`recording.Recorder`'s `write`).
"""
from __future__ import annotations

from typing import Callable, Sequence

from hrc_localizer.runtime import compose
from hrc_localizer.runtime.inputs import sensing_latency_s
from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.spec import RunSpec
from robot_bridge.ssm import SsmParams

ALL_STREAMS = ("uwb", "imu", "baro_tag", "baro_base")


def _discard(topic, log_time_ns, publish_time_ns, msg) -> None:
    pass


class EmbeddedSafety:
    """Localizer (20 Hz) and safety monitor (1 kHz) of one cell, driven by the caller's loop."""

    def __init__(self, spec: RunSpec, emit: Callable | None = None) -> None:
        self.spec = spec
        emit = emit or _discard
        self._localizer = compose.build_localizer(spec, emit)
        self._monitor = compose.build_monitor(spec, emit).stage.monitor
        self.hand = None

    @classmethod
    def from_cell_file(cls, cell_path, **kwargs) -> "EmbeddedSafety":
        """From a cell file (with its [robot] table); keyword arguments as `from_cell`."""
        from hrc_localizer.cell import load_cell
        return cls.from_cell(load_cell(cell_path), **kwargs)

    @classmethod
    def from_cell(cls, cell, method: str | None = None, model: str | None = None,
                  streams: Sequence[str] = ALL_STREAMS, params: RuntimeParams = RuntimeParams(),
                  emit: Callable | None = None) -> "EmbeddedSafety":
        """From a `Cell` with a robot: `method` None = the recommended estimator; `streams` the sensor
        streams the caller will feed (the watchdog reports the others stale, so list only those the cell
        has)."""
        from hrc_localizer import methods
        from hrc_localizer.errors import InputError
        from hrc_localizer.runtime.programs import program_for
        if cell.robot is None:
            raise InputError("the cell has no [robot] table: the monitor needs the robot's base pose",
                             file=cell.source or None)
        estimator = methods.resolve(method, cell, model)
        spec = RunSpec(cell_toml=cell.to_toml(), estimator=estimator, uncertainty=methods.uncertainty(estimator),
                       devices=(), ssm=SsmParams(sensing_latency_s=sensing_latency_s(cell.devices)),
                       program=program_for("embedded"), runtime=params, mode="live",
                       record_streams=tuple(streams))
        return cls(spec, emit)

    @property
    def method(self) -> str:
        return self.spec.estimator.method

    def feed(self, t_ns: int, record) -> None:
        """One parsed sensor record (`RangeFrame`, `ImuSample`, `BaroSample`) the caller received at `t_ns`."""
        self._localizer.record(t_ns, record)

    def localize(self, t_ns: int):
        """The 20 Hz tick: returns the `HandObservation` the monitor will judge until the next tick."""
        self._localizer.tick(t_ns)
        self.hand = self._localizer.hand
        return self.hand

    def monitor(self, t_ns: int, joint_state, nominal_dq_radps=None):
        """The 1 kHz safety tick: the `ScaleDecision` (scale in [0, 1] and its reason) for the robot's state
        `joint_state` (`robot_bridge.records.JointState`) and the joint velocity the robot's own trajectory
        would have at full speed (`nominal_dq_radps`, (7,) rad/s; None: the measured one). Before the first
        `localize` there is no hand observation and the scale is 0."""
        decision, _separation = self._monitor.tick(t_ns, self.hand, joint_state, nominal_dq_radps)
        return decision
