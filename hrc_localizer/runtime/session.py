"""The composition root of `run`: takes the command line's `RunOptions` (made into a `RunSpec` and the
run's devices by `inputs`), starts the helper processes, runs the loop, and writes the summary. The CLI
(`run`, and `campaign` for its worst runs) and the loop benchmark import this module; everything a run is
built from comes from `compose` and the spec, which replay reads back.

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

import json
import signal
from pathlib import Path
from typing import Callable

from hrc_localizer.runtime.inputs import RunInputs, RunOptions, inputs_for
from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.spec import RunSpec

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
                        chunk_bytes=p.chunk_bytes, buffer_bytes=p.record_buffer_bytes,
                        drop_when_full=spec.mode != "simulated", sinks=sinks)
    return recorder, live


def _clock_and_pacer(realtime: bool, params: RuntimeParams):
    from firmware_io.clock import ManualClock, MonotonicClock
    from hrc_localizer.runtime.timing import LoopClock, RealtimePacer, SimulatedPacer
    if realtime:
        clock = LoopClock(MonotonicClock())  # loop time 0 = now
        return clock, RealtimePacer(clock, params.spin_ns)
    clock = ManualClock(0)
    return clock, SimulatedPacer(clock)


class RealRobot:
    """A real Panda for `run --robot franka`: connected before the run (its pose goes into the spec), then
    the pacer of the loop (its 1 kHz packets are the ticks) and its port; closed (motion stopped) at the end."""

    def __init__(self, opts: RunOptions) -> None:
        from robot_bridge.franka_port import FrankaPort
        from hrc_localizer.runtime.robot import PacedRobot
        from hrc_localizer.runtime.timing import RobotPacer
        self.pacer = RobotPacer(None)
        self.port = FrankaPort(opts.robot_ip, self.pacer, opts.robot_interface)  # states on the robot's time
        self.pacer.port = self.port
        self.robot = PacedRobot(self.pacer, self.port)

    def connect(self, spec: RunSpec) -> RunSpec:
        """Connect; the spec with where the arm stands (the program leads in from there)."""
        import dataclasses
        self.port.connect()
        return dataclasses.replace(spec, robot_start_q_rad=tuple(float(q) for q in self.port.initial_q_rad))

    def close(self) -> None:
        self.port.close()


def _run_loop(opts: RunOptions, inputs: RunInputs, recorder, progress, real_robot: RealRobot | None = None):
    """Start the localizer process, build the monitor side, run the loop. Returns (trace, monitor parts,
    robot port, realtime setup applied or None)."""
    from hrc_localizer.runtime import compose
    from hrc_localizer.runtime.localizer_process import LocalizerProcess
    from hrc_localizer.runtime.loop import CellLoop
    from hrc_localizer.runtime.provenance import CLOCK_RECORD, clock_record
    from hrc_localizer.runtime.scene import SceneBuilder
    from hrc_localizer.runtime.timing import SimulatedPacer, pin_loop_cpu, realtime_setup, realtime_teardown, unpin

    spec, params = inputs.spec, inputs.spec.runtime
    realtime = spec.mode != "simulated"
    # a pacer whose ticks always land on their deadlines lets the process compute localizer ticks ahead
    exact = not realtime and SimulatedPacer.lands_on_deadlines
    schedule = (params.localizer_period_ns, params.localizer_phase_ns, inputs.duration_ns) if exact else None
    # the localizer process starts first: it loads its model while this process builds the rest
    localizer = LocalizerProcess(spec, inputs.devices, schedule)
    setup = pinned = None
    try:
        parts = compose.build_monitor(spec, recorder.write)
        scene = SceneBuilder(spec.cell(), parts.panda, recorder.write) if params.scene_period_ns else None
        localizer.wait_ready()
        if realtime:  # after every start-up allocation (gc.freeze) and once the helper processes run
            setup = realtime_setup((localizer.pid, recorder.pid))
        else:  # the loop and the localizer on CPUs of their own here too (the localizer's tick tail)
            pinned = pin_loop_cpu((localizer.pid, recorder.pid))
        clock, pacer = _clock_and_pacer(realtime, params)
        recorder.add_metadata(CLOCK_RECORD, clock_record(clock, spec.mode))  # what log time 0 is
        if real_robot is not None:  # the robot's packets pace the loop
            pacer, robot = real_robot.pacer, real_robot.robot
        else:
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
        unpin(pinned)
        localizer.close()
    return trace, parts, robot, setup


def run(opts: RunOptions, note: Callable[[str], None] = print, progress=None, trace_out: list | None = None,
        summarize_run: bool = True) -> tuple[dict, list[Path]]:
    """Run one scenario (or, with `opts.live`, the cell's devices) end to end. Returns (summary, recording
    parts). `progress(t_ns, trace)` is called every 10 s of loop time; `trace_out` receives the loop trace."""
    from hrc_localizer.runtime.outcome import run_summary

    inputs = inputs_for(opts)
    real_robot = RealRobot(opts) if opts.robot == "franka" else None
    try:
        if real_robot is not None:
            inputs.spec = real_robot.connect(inputs.spec)
            note(f"robot: Panda at {opts.robot_ip} ({opts.robot_interface} interface), found at "
                 f"q = {[round(q, 3) for q in inputs.spec.robot_start_q_rad]} rad")
        spec = inputs.spec
        recorder, live = _recorder(opts, spec, note)
        try:
            trace, parts, robot, setup = _run_loop(opts, inputs, recorder, progress, real_robot)
        finally:
            recorder.close()
            if live is not None:
                live.close()
    finally:
        if real_robot is not None:
            real_robot.close()  # stops the robot's motion, also after a fault
    if trace_out is not None:
        trace_out.append(trace)
    if not summarize_run:
        return {}, recorder.parts
    extra = {"recording": [str(p) for p in recorder.parts], "recording_gaps": recorder.gap_summary()}
    if setup is not None:
        extra["realtime_setup"] = setup
    summary = run_summary(spec, trace, parts, robot, extra)
    if opts.summary:
        Path(opts.summary).parent.mkdir(parents=True, exist_ok=True)
        Path(opts.summary).write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return summary, recorder.parts
