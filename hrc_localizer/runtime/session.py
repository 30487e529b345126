"""The composition root of `run`: turns the command line's `RunOptions` into a `RunSpec` and the run's
devices, starts the helper processes, runs the loop, and writes the summary. Only the CLI imports this
module; everything a run is built from comes from `compose` and the spec, which replay reads back.

Three processes: this one runs the 1 kHz loop (monitor, program, robot port); the localizer process
(`localizer_process`: devices, parsers, estimator) and the MCAP writer process (`mcap_writer`) start first
and load while this one builds the rest.

Simulated mode: `scenarios.simulate` -> `SimulatedDevices` (bytes) on a `ManualClock` + `SimulatedPacer`.
Log-driven (`--log`): a CSV sensor log's records (`LogDevices`) instead of device bytes, on the same clock.
Realtime mode (`--realtime`): the same, paced on the monotonic clock (sleep-then-spin), after
`realtime_setup()` (the loop on a CPU of its own). Live mode (`--live`): the cell's `[devices]` on serial
ports (`LiveDeviceSpec`, opened in the localizer process), in real time. A real robot replaces the
simulated port behind the same `RobotPort` protocol (robot_bridge.port); the loop does not change.
"""
from __future__ import annotations

import dataclasses
import json
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.spec import RunSpec

# a live run without --duration runs until Ctrl-C (or this long)
LIVE_UNTIL_STOPPED_NS = 10 * 365 * 24 * 3600 * 10**9


@dataclass
class RunOptions:
    """Everything `run` was asked for (the command line, parsed)."""

    scenario: str | None
    seed: int = 1
    method: str | None = None
    duration_s: float | None = None
    realtime: bool = False
    foxglove: bool = False
    out: str = "run.mcap"
    summary: str | None = None
    cell: str | None = None
    model: str | None = None
    faults: tuple[str, ...] = ()
    plot: bool = True
    params: RuntimeParams = field(default_factory=RuntimeParams)
    live: bool = False  # the cell's [devices] on serial ports, in real time, until duration_s or Ctrl-C
    log: str | None = None  # a CSV sensor log driving the run instead of a scenario (needs `cell`)

    @property
    def mode(self) -> str:
        return "live" if self.live else "realtime" if self.realtime else "simulated"


@dataclass
class RunInputs:
    """A run's spec and where its data comes from: the devices (`SimulatedDevices`, or a `LiveDeviceSpec`
    opened in the localizer process), loop time to run (ns) and, for the scripted arm scenarios, their
    joint trajectory (t_s, q_rad)."""

    spec: RunSpec
    devices: Any
    duration_ns: int
    joints: Any = None


def _spec(opts: RunOptions, cell, devices, program, duration_ns: int) -> RunSpec:
    from hrc_localizer import methods
    return RunSpec(cell_toml=cell.to_toml(), estimator=methods.resolve(opts.method, cell, opts.model),
                   devices=tuple(devices), program=program, runtime=opts.params,
                   scenario="live" if opts.live else opts.scenario, seed=None if opts.live else opts.seed,
                   mode=opts.mode, duration_s=duration_ns / 1e9, faults=tuple(opts.faults),
                   command=tuple(sys.argv[1:]))


def scenario_inputs(opts: RunOptions) -> RunInputs:
    """A simulated scenario: the scenario's records turned into device bytes, in the cell with the
    offsets its simulated calibration found."""
    import scenarios
    from hrc_localizer.cell import load_cell, parse_cell
    from hrc_localizer.runtime.devices import Outage, SimulatedDevices
    from hrc_localizer.runtime.programs import program_for
    from hrc_localizer.scenario_bridge import to_cell_spec

    outages = tuple(Outage.parse(f) for f in opts.faults)
    base_cell = _cell_with_robot(opts, "a run") if opts.cell else load_cell(scenarios.default_cell_path())
    overrides = {} if opts.duration_s is None else {"duration_s": float(opts.duration_s)}
    sim = scenarios.simulate(opts.scenario, opts.seed, to_cell_spec(base_cell), **overrides)
    calibrated = base_cell.with_offsets({a: (off, sim.calibration_sd_m, sim.range_sd_m)
                                         for a, off in sim.calibrated_offsets_m.items()})
    # the cell parsed back from its own text, as the localizer process and replay will see it
    cell = parse_cell(calibrated.to_toml(), source=f"<cell of {calibrated.name}>")
    epoch_ns = int(round(1e9 / float(sim.metadata["sensor_params"]["timing"]["tick_hz"])))
    devices = SimulatedDevices(sim.records, cell.anchor_ids, epoch_ns=epoch_ns, outages=outages)
    program = program_for(opts.scenario)
    if program.kind == "scenario" and sim.joints is None:
        raise ValueError(f"scenario {opts.scenario!r} has no joint trajectory for its scripted robot")
    duration_ns = int(round(float(sim.metadata["duration_s"]) * 1e9))
    return RunInputs(_spec(opts, cell, devices.configs, program, duration_ns), devices, duration_ns, sim.joints)


def _cell_with_robot(opts: RunOptions, what: str):
    """The --cell of a run that needs one, with its [robot] table (the robot's pose decides safety)."""
    from hrc_localizer.cell import load_cell
    from hrc_localizer.errors import InputError
    if not opts.cell:
        raise InputError(f"{what} needs --cell CELL.toml")
    cell = load_cell(opts.cell)
    if cell.robot is None:
        raise InputError(f"the cell has no [robot] table: {what} needs the robot's base pose", file=opts.cell)
    return cell


def log_inputs(opts: RunOptions) -> RunInputs:
    """A CSV sensor log (truth columns optional) as the run's input: its records arrive at their own times
    (first record at loop time 0); the robot does the default program."""
    from firmware_io.records import BaroSample, ImuSample, RangeFrame
    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime.devices import LogDevices
    from hrc_localizer.runtime.programs import program_for
    from hrc_localizer.sensor_log import read_sensor_log

    cell = _cell_with_robot(opts, "a log-driven run")
    log = read_sensor_log(opts.log, cell)
    if not log.records:
        raise InputError("the log has no records", file=opts.log)
    devices = LogDevices(log.records, origin_ns=log.records[0].t_ns)
    span_ns = devices.end_ns + opts.params.localizer_period_ns
    duration_ns = span_ns if opts.duration_s is None else min(span_ns, int(round(opts.duration_s * 1e9)))
    present = {type(r) for r in log.records}
    streams = tuple(s for s, there in (("uwb", RangeFrame in present), ("imu", ImuSample in present),
                                       ("baro_tag", log.has_tag_baro), ("baro_base", log.has_base_baro)) if there)
    spec = _spec(opts, cell, (), program_for("log"), duration_ns)
    return RunInputs(dataclasses.replace(spec, scenario=f"log {Path(opts.log).name}", seed=None,
                                         record_streams=streams), devices, duration_ns)


def live_inputs(opts: RunOptions) -> RunInputs:
    """Live hardware: the cell's `[devices]` on their serial ports; the robot program is the default cycle."""
    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime.devices import LiveDeviceSpec
    from hrc_localizer.runtime.programs import program_for

    cell = _cell_with_robot(opts, "a live run")
    if not cell.devices:
        raise InputError("the cell has no [devices] tables: a live run reads its sensors from serial ports",
                         file=opts.cell)
    duration_ns = LIVE_UNTIL_STOPPED_NS if opts.duration_s is None else int(round(opts.duration_s * 1e9))
    return RunInputs(_spec(opts, cell, cell.devices, program_for("live"), duration_ns),
                     LiveDeviceSpec(tuple(cell.devices)), duration_ns)


def _recorder(opts: RunOptions, spec: RunSpec, note: Callable[[str], None]):
    """(Recorder, live Foxglove view or None): the recording, started with the run's metadata."""
    from hrc_localizer.runtime.provenance import build_metadata
    from hrc_localizer.runtime.recording import Recorder
    live, sinks = None, ()
    if opts.foxglove:
        from hrc_localizer.runtime.foxglove_live import LiveView
        live = LiveView()
        sinks = (live.sink,)
        note(f"foxglove: serving the recording's topics on ws://{live.host}:{live.port} (localhost only)")
    p = spec.runtime
    recorder = Recorder(opts.out, build_metadata(spec), flush_period_ns=p.flush_period_ns, max_bytes=p.max_bytes,
                        chunk_bytes=p.chunk_bytes, sinks=sinks)
    return recorder, live


def _clock_and_pacer(realtime: bool, params: RuntimeParams):
    from firmware_io.clock import ManualClock, MonotonicClock
    from hrc_localizer.runtime.timing import LoopClock, RealtimePacer, SimulatedPacer
    if realtime:
        clock = LoopClock(MonotonicClock())  # loop time 0 = now
        return clock, RealtimePacer(clock, params.spin_ns)
    clock = ManualClock(0)
    return clock, SimulatedPacer(clock)


def _run_loop(opts: RunOptions, inputs: RunInputs, recorder, progress):
    """Start the localizer process, build the monitor side, run the loop. Returns (trace, monitor parts,
    robot port, realtime setup applied or None)."""
    from hrc_localizer.runtime import compose
    from hrc_localizer.runtime.localizer_process import LocalizerProcess
    from hrc_localizer.runtime.loop import CellLoop
    from hrc_localizer.runtime.scene import SceneBuilder
    from hrc_localizer.runtime.timing import SimulatedPacer, realtime_setup, realtime_teardown

    spec, params = inputs.spec, inputs.spec.runtime
    realtime = spec.mode != "simulated"
    # a pacer whose ticks always land on their deadlines lets the process compute localizer ticks ahead
    exact = not realtime and SimulatedPacer.lands_on_deadlines
    schedule = (params.localizer_period_ns, params.localizer_phase_ns, inputs.duration_ns) if exact else None
    # the localizer process starts first: it loads its model while this process builds the rest
    localizer = LocalizerProcess(spec, inputs.devices, schedule)
    setup = None
    try:
        parts = compose.build_monitor(spec, recorder.write)
        scene = SceneBuilder(spec.cell(), parts.panda, recorder.write) if params.scene_period_ns else None
        localizer.wait_ready()
        if realtime:  # after every start-up allocation (gc.freeze) and once the helper processes run
            setup = realtime_setup((localizer.pid, recorder.pid))
        clock, pacer = _clock_and_pacer(realtime, params)
        robot = compose.build_robot(spec, parts, clock, inputs.joints)
        loop = CellLoop(clock=clock, pacer=pacer, localizer=localizer, monitor=parts.stage, robot=robot,
                        recorder=recorder, params=params, duration_ns=inputs.duration_ns, scene=scene,
                        on_progress=progress)
        # a live run ends with Ctrl-C: the loop finishes its tick, the recording and summary are complete
        previous = signal.signal(signal.SIGINT, lambda *_: loop.stop()) if opts.live else None
        localizer.start(getattr(clock, "origin_ns", 0))  # live devices open now, on the loop's time base
        try:
            trace = loop.run()
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            if setup is not None:
                realtime_teardown(setup)
    finally:
        localizer.close()
    return trace, parts, robot, setup


def run(opts: RunOptions, note: Callable[[str], None] = print, progress=None, trace_out: list | None = None,
        summarize_run: bool = True) -> tuple[dict, list[Path]]:
    """Run one scenario (or, with `opts.live`, the cell's devices) end to end. Returns (summary, recording
    parts). `progress(t_ns, trace)` is called every 10 s of loop time; `trace_out` receives the loop trace."""
    from hrc_localizer.runtime.coverage import zd_coverage
    from hrc_localizer.runtime.health import health_warnings, sensor_health
    from hrc_localizer.runtime.programs import nominal_cycle_s
    from hrc_localizer.runtime.summary import summarize

    inputs = live_inputs(opts) if opts.live else log_inputs(opts) if opts.log else scenario_inputs(opts)
    spec = inputs.spec
    recorder, live = _recorder(opts, spec, note)
    try:
        trace, parts, robot, setup = _run_loop(opts, inputs, recorder, progress)
    finally:
        recorder.close()
        if live is not None:
            live.close()
    if trace_out is not None:
        trace_out.append(trace)
    if not summarize_run:
        return {}, recorder.parts
    nominal = nominal_cycle_s(parts.panda, spec.program.cycle_rad) if spec.apply_scale else None
    meta = {"scenario": spec.scenario, "seed": spec.seed, "method": spec.estimator.method,
            "estimator": spec.estimator.description, "mode": spec.mode,
            "recording": [str(p) for p in recorder.parts]}
    if setup is not None:
        meta["realtime_setup"] = setup
    summary = summarize(trace, panda=parts.panda, monitor=parts.stage.monitor, program=parts.program,
                        nominal_cycle_s=nominal, scripted=not spec.apply_scale, meta=meta,
                        robot_faults=len(robot.faults))
    summary.update(zd_coverage(trace))
    summary["sensor_health"] = sensor_health(trace.sensor_states)
    summary["warnings"] = health_warnings(trace.sensor_states)
    if opts.summary:
        Path(opts.summary).parent.mkdir(parents=True, exist_ok=True)
        Path(opts.summary).write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return summary, recorder.parts
