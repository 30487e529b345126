"""The two stages of the cell loop, shared by `run` and `replay` (so replay re-executes the same code).

`LocalizerStage` (20 Hz): device bytes -> firmware_io parsers -> watchdog + front end -> estimator ->
integrity monitor -> uncertainty calibration -> `Estimate` -> `HandObservation` for the monitor. `MonitorStage` (1 kHz): joint state + hand observation
-> `SafetyMonitor.tick` (the one speed-scale authority) -> robot program step -> joint command.

Both stages report what they consume and produce through `emit(topic, log_time_ns, publish_time_ns, msg)`
(msg: a dict, or for the 1 kHz topics the robot_bridge record itself, see `topics.message_bytes`)
in pipeline order: the recorder in `run`, the comparator in `replay`. Neither reads a clock: the loop passes
`t_ns`.

How an estimate and the sensors' health become the monitor's `HandObservation` is the policy of
`hand_observation` (its own module).
"""
from __future__ import annotations

from typing import Callable, Sequence


from firmware_io.capture import CaptureRecord
from firmware_io.config import DeviceConfig
from firmware_io.errors import ParseErrorEvent
from firmware_io.records import SensorStatus
from firmware_io.watchdog import Watchdog, WatchdogParams, sensor_key
from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.hand_observation import hand_observation, hand_status

Emit = Callable[[str, int, int, dict], None]

# the wrap of a sequence counter where no device says (records without a sequence number are not checked)
DEFAULT_SEQ_MODULUS = 65536


def watchdog_for(configs: Sequence[DeviceConfig], params, extra_streams: Sequence[str] = ()) -> Watchdog:
    """One watchdog entry per stream the devices carry (the parser registry says which, and where their
    sequence counters wrap), plus `extra_streams` (the streams of a log-driven run, which has no devices);
    staleness limits from RuntimeParams."""
    stale = {"uwb": params.uwb_stale_ns, "imu": params.imu_stale_ns, "baro_tag": params.baro_stale_ns,
             "baro_base": params.baro_stale_ns}
    modulus: dict[str, int] = {}
    for c in configs:
        for stream in c.streams:
            if c.sequence_modulus is not None:
                modulus.setdefault(stream, c.sequence_modulus)
    streams = sorted({s for c in configs for s in c.streams} | set(extra_streams))
    return Watchdog({s: WatchdogParams(stale_after_ns=stale[s], seq_modulus=modulus.get(s, DEFAULT_SEQ_MODULUS))
                     for s in streams})


class LocalizerStage:
    """Parsing, health and localisation. `hand` is the latest `HandObservation` (None before the first tick).
    `emit` None: nobody listens (a headless run), so the messages are not even built."""

    def __init__(self, cell, estimator, device_configs: Sequence[DeviceConfig], params, emit: Emit | None,
                 record_streams: Sequence[str] = (), integrity=None, uncertainty=None) -> None:
        from firmware_io.sources import DeviceDecoder
        from hrc_localizer.frontend import Frontend

        self.cell = cell
        self.estimator = estimator
        self.integrity = integrity  # an `IntegrityMonitor` after the estimator (None: the estimate as it is)
        # the `UncertaintyCalibration` of the estimate's covariance (None: the estimator's own), last: the
        # integrity monitor's inflation is the estimator's word too, and the calibration was fitted after it
        self.uncertainty = uncertainty
        self.configs = {c.name: c for c in device_configs}
        self.decoder = DeviceDecoder(device_configs)
        self.frontend = Frontend(cell)
        self.watchdog = watchdog_for(device_configs, params, record_streams)
        self.emit = emit
        self.hand = None
        self.estimate = None
        self.statuses: list[SensorStatus] = []
        self.parse_errors = 0
        self._last_range_ns: int | None = None
        self._last_finite_p = None
        self._anchor_centroid = cell.positions_m().mean(axis=0)

    # -- inputs -----------------------------------------------------------------------------------------
    def capture(self, t_ns: int, cap: CaptureRecord) -> None:
        """One chunk of device bytes consumed at loop time `t_ns`: log it, parse it, feed the records."""
        if self.emit is not None:
            self.emit(T.RAW_PREFIX + cap.port, t_ns, cap.t_ns, T.raw_msg(cap))
        for _dev, item in self.decoder.ingest(cap):
            if isinstance(item, ParseErrorEvent):
                self.parse_errors += 1
            else:
                self.record(t_ns, item)

    def record(self, t_ns: int, rec) -> None:
        """One parsed sensor record consumed at `t_ns` (also the entry point for recordings without bytes)."""
        topic = T.sensor_topic(rec)
        if topic is None:
            return  # e.g. an MS5611 PROM: parser-internal
        if self.emit is not None:
            self.emit(topic, t_ns, rec.t_ns, T.sensor_msg(topic, rec))
        key = sensor_key(rec)
        if key in self.watchdog.params:
            self.watchdog.observe_record(rec, key)
        if self.integrity is not None:
            self.integrity.observe(rec)  # raw values, also those the front end will drop
        self.frontend.feed(rec)

    def source_status(self, t_ns: int, st: SensorStatus) -> None:
        """A source's connect/disconnect word about a device consumed at loop time `t_ns` (an input: logged,
        so replay reproduces a disconnect): applies to every stream the device carries."""
        if self.emit is not None:
            self.emit(T.SOURCE_STATUS, t_ns, st.t_ns, T.source_status_msg(st))
        cfg = self.configs.get(st.sensor)
        for stream in cfg.streams if cfg else ():
            if stream in self.watchdog.params:
                self.watchdog.set_connected(stream, st.state != "disconnected", st.detail)

    # -- the 20 Hz tick ---------------------------------------------------------------------------------------
    def tick(self, t_ns: int) -> None:
        """The 20 Hz tick at `t_ns`: watchdog, front end, estimator, hand observation; emits the estimate
        and `/runtime/status` (its deadline counts are the loop's: it fills them in when it takes them)."""
        statuses = self.watchdog.check(t_ns)
        self.statuses = statuses
        for st in statuses:
            self.frontend.feed(st)
        inputs = self.frontend.tick(t_ns)
        # the hand's age runs from the newest range the front end accepted: a frame of impossible ranges
        # (negative, longer than the cell allows, NaN) is no news of the hand
        for obs in inputs.new_ranges:
            if self._last_range_ns is None or obs.t_ns > self._last_range_ns:
                self._last_range_ns = obs.t_ns
        est = self.estimator.step(inputs)
        report = None
        if self.integrity is not None:
            est, report = self.integrity.check(inputs, est)
        states = {s.sensor: s.state for s in statuses}
        if self.uncertainty is not None:  # calibrated for the status the monitor will see
            est = self.uncertainty.apply(est, hand_status(str(est.status), states))
        self.estimate = est
        self.hand, self._last_finite_p = hand_observation(t_ns, est, states, self._last_range_ns,
                                                          self._last_finite_p, self._anchor_centroid)
        if self.emit is None:
            return
        age_ns, status = self.hand.age_ns, self.hand.status
        self.emit(T.ESTIMATE, t_ns, t_ns, T.estimate_msg(est, age_ns))
        if report is not None:
            self.emit(T.INTEGRITY, t_ns, t_ns, T.integrity_msg(report))
        self.emit(T.STATUS, t_ns, t_ns, {
            "t_ns": t_ns, "hand_status": status, "parse_errors": self.parse_errors,
            "sensors": {s.sensor: {"state": s.state, "detail": s.detail, "age_ms": T.num(s.age_ms)} for s in statuses},
            "deadline_misses": {}, "late_ticks": {}})


class MonitorStage:
    """The 1 kHz safety tick. `program` is a `CyclicProgram` (the monitor's scale drives it) or None (the arm
    follows a scripted trajectory; the scale is computed and recorded but not applied)."""

    def __init__(self, monitor, program, emit: Emit, motion: str = "outlook") -> None:
        self.monitor = monitor
        self.program = program
        self.emit = emit
        # what the monitor is told of the program's motion (`RuntimeParams.monitor_motion`)
        self._motion = None if program is None else program.outlook if motion == "outlook" else program.nominal_velocity_radps
        self.decision = None
        self.separation = None
        self.stop_sim = None  # the monitor's stop simulated from this tick's state (for the summary), or None

    def tick(self, t_ns: int, js, hand):
        """Returns the joint command for the robot (None in scripted mode)."""
        self.emit(T.JOINT_STATE, t_ns, js.t_ns, js)
        dec, sep = self.monitor.tick(t_ns, hand, js, None if self._motion is None else self._motion())
        self.decision, self.separation, self.stop_sim = dec, sep, self.monitor.stop_sim
        self.emit(T.SEPARATION, t_ns, t_ns, sep)
        self.emit(T.SCALE, t_ns, t_ns, dec)
        if self.program is None:
            return None
        return self.program.step(t_ns, dec)
