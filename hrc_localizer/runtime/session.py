"""The composition root of `run`: reads the configuration once, builds every part, runs the loop, writes
the recording and the summary. Also `build_pipeline`, which `replay` uses to rebuild the identical stages
from a recording's metadata.

Three processes: this one runs the 1 kHz loop (monitor, program, robot port); the localizer process
(`localizer_process`: devices, parsers, estimator) and the MCAP writer process (`mcap_writer`) start first
and load while this one builds the rest.

Simulated mode: `scenarios.simulate` -> `SimulatedDevices` (bytes) on a `ManualClock` + `SimulatedPacer`.
Realtime mode (`--realtime`): the same, paced on the monotonic clock (sleep-then-spin), after
`realtime_setup()` (the loop on a CPU of its own). Live hardware would swap `SimulatedDevices` for
`LiveDevices(cell.devices, clock)` (opened in the localizer process) and `SimRobotPort` for a real
`RobotPort` (robot_bridge.franka_port) -- the loop does not change.
"""
from __future__ import annotations

import dataclasses
import json
import platform
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hrc_localizer.runtime.params import RuntimeParams, dumps

DETERMINISTIC_METHODS = ("sgl", "wls", "lskf", "robust-ekf")
LEARNED_TOLERANCE_M = 1e-5  # ONNX Runtime is not bit-exact across builds (FACTS): replay compares within this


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


@dataclass
class RunInputs:
    """Where a run's data comes from: the cell (TOML text and parsed), the devices (`SimulatedDevices`, or a
    `LiveDeviceSpec` opened in the localizer process), loop time to run (ns), the robot program and, for the
    scripted arm scenarios, their joint trajectory (t_s, q_rad)."""

    cell_text: str
    cell: Any
    devices: Any
    device_configs: tuple
    duration_ns: int
    program: Any
    joints: Any = None


def scenario_inputs(opts: RunOptions) -> RunInputs:
    """A simulated scenario: the scenario's records turned into device bytes."""
    import scenarios
    from hrc_localizer.cell import load_cell
    from hrc_localizer.runtime.devices import Outage, SimulatedDevices
    from hrc_localizer.runtime.programs import program_for
    from hrc_localizer.scenario_bridge import to_cell_spec

    outages = tuple(Outage.parse(f) for f in opts.faults)
    base_cell = load_cell(opts.cell or scenarios.default_cell_path())
    overrides = {} if opts.duration_s is None else {"duration_s": float(opts.duration_s)}
    sim = scenarios.simulate(opts.scenario, opts.seed, to_cell_spec(base_cell), **overrides)
    cell_text, cell = scenario_cell(opts.cell, dict(sim.calibrated_offsets_m), sim.calibration_sd_m, sim.range_sd_m)
    epoch_ns = int(round(1e9 / float(sim.metadata["sensor_params"]["timing"]["tick_hz"])))
    devices = SimulatedDevices(sim.records, cell.anchor_ids, epoch_ns=epoch_ns, outages=outages)
    prog = program_for(opts.scenario)
    if prog.kind == "scenario" and sim.joints is None:
        raise ValueError(f"scenario {opts.scenario!r} has no joint trajectory for its scripted robot")
    return RunInputs(cell_text, cell, devices, devices.configs, int(round(float(sim.metadata["duration_s"]) * 1e9)),
                     prog, sim.joints)


# a live run without --duration runs until Ctrl-C (or this long)
LIVE_UNTIL_STOPPED_NS = 10 * 365 * 24 * 3600 * 10**9


def live_inputs(opts: RunOptions) -> RunInputs:
    """Live hardware: the cell's `[devices]` on their serial ports; the robot program is the default cycle."""
    from hrc_localizer.cell import load_cell
    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime.devices import LiveDeviceSpec
    from hrc_localizer.runtime.programs import program_for

    if not opts.cell:
        raise InputError("a live run needs --cell CELL.toml with the [devices] of the tag and the base")
    cell = load_cell(opts.cell)
    if not cell.devices:
        raise InputError("the cell has no [devices] tables: a live run reads its sensors from serial ports",
                         file=opts.cell)
    if cell.robot is None:
        raise InputError("the cell has no [robot] table: a live run needs the robot's base pose", file=opts.cell)
    duration_ns = LIVE_UNTIL_STOPPED_NS if opts.duration_s is None else int(round(opts.duration_s * 1e9))
    return RunInputs(cell.to_toml(), cell, LiveDeviceSpec(tuple(cell.devices)), tuple(cell.devices), duration_ns,
                     program_for("live"))


def build_metadata(cell_toml: str, config: dict, estimator) -> dict[str, dict[str, str]]:
    """`cell`, `build` and `config` metadata records."""
    from hrc_localizer import __version__
    models = model_hashes(estimator)
    build = {"package": "hrc-localizer", "version": __version__, "python": platform.python_version(),
             "numpy": np.__version__, "models": json.dumps(models, sort_keys=True), "source_sha256": source_sha256()}
    for kind, sha in models.items():
        build[f"model_sha256.{kind}"] = sha
    return {"cell": {"toml": cell_toml}, "build": build, "config": {"json": dumps(config)}}


def source_sha256() -> str:
    """sha256 over the Python sources of the four packages (path + content, sorted): replay uses it to tell a
    code change from a reproducibility problem."""
    import hashlib
    import importlib
    h = hashlib.sha256()
    for pkg in ("firmware_io", "robot_bridge", "scenarios", "hrc_localizer"):
        root = Path(importlib.import_module(pkg).__file__).resolve().parent
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root.parent)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def model_hashes(estimator) -> dict[str, str]:
    """sha256 of every learned model inside the estimator (itself, or wrapped: `learned`, `ekf`), keyed by
    the model's method; {} when it uses none."""
    out: dict[str, str] = {}
    seen, todo = set(), [estimator]
    while todo:
        e = todo.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        sha = getattr(type(e), "sha256", None)
        if sha is not None:
            try:
                out[str(getattr(e, "method", "model"))] = str(e.sha256)
            except Exception:  # noqa: BLE001 - a model without a manifest: nothing to record
                pass
        todo += [getattr(e, a, None) for a in ("learned", "ekf", "inner", "base")]
    return out


def make_estimator(cell, method: str | None, model: str | None = None):
    """(estimator, description, method_arg). `method` None = the recommended estimator."""
    if method in (None, "recommended"):
        from hrc_localizer.recommended import recommended_estimator
        est, desc = recommended_estimator(cell, model)
        return est, desc, "recommended"
    from hrc_localizer.estimators import ESTIMATORS, make_estimator as make
    try:
        import hrc_localizer.learned as learned
        if "lstm" not in ESTIMATORS:
            learned.register(ESTIMATORS)
    except ImportError:
        pass
    kw = {"model": model} if model else {}
    est = make(method, cell, **kw)
    return est, method, method


def scenario_cell(cell_path: str | None, sim_offsets: dict | None, calibration_sd: float | None, range_sd: float | None):
    """The cell the run uses, as TOML text and as the `Cell` parsed back from that text (so replay, which
    only has the text, rebuilds exactly the same cell)."""
    import scenarios
    from hrc_localizer.cell import load_cell, parse_cell
    cell = load_cell(cell_path or scenarios.default_cell_path())
    if sim_offsets:
        cell = cell.with_offsets({a: (off, calibration_sd, range_sd) for a, off in sim_offsets.items()})
    text = cell.to_toml()
    return text, parse_cell(text, source=f"<cell of {cell.name}>")


def build_localizer(cell, config: dict, emit: Callable, params: RuntimeParams):
    """The `LocalizerStage` of a config dict (in `run`'s localizer process, and in replay)."""
    from firmware_io.config import DeviceConfig
    from hrc_localizer.runtime.stages import LocalizerStage

    est, _desc, _ = make_estimator(cell, config["method_arg"] if config["method_arg"] != "recommended" else None,
                                   config.get("model"))
    if est.method != config["estimator"]:
        raise ValueError(f"estimator {est.method!r} differs from the recorded {config['estimator']!r}")
    devices = [DeviceConfig(**d) for d in config["devices"]]
    return LocalizerStage(cell, est, devices, params, emit)


def build_monitor(cell, config: dict, emit: Callable):
    """MonitorStage, program and panda of a config dict (shared by run and replay)."""
    from robot_bridge.monitor import MonitorParams, SafetyMonitor
    from robot_bridge.panda_model import load_panda
    from robot_bridge.ssm import SsmParams
    from hrc_localizer.runtime.programs import CyclicProgram
    from hrc_localizer.runtime.stages import MonitorStage

    robot = cell.robot
    panda = load_panda(robot.base_position_m, robot.base_rpy_deg) if robot else load_panda((0, 0.6, 0.75), (0, 0, -90))
    monitor = SafetyMonitor(panda, SsmParams(**config["ssm"]), MonitorParams(**config["monitor"]))
    prog = config["program"]
    program = CyclicProgram(panda, np.asarray(prog["cycle_rad"], dtype=float)) if prog["kind"] == "cycle" else None
    return MonitorStage(monitor, program, emit), program, panda


def build_pipeline(cell, config: dict, emit: Callable, params: RuntimeParams):
    """LocalizerStage, MonitorStage, program and panda from a config dict (replay)."""
    localizer = build_localizer(cell, config, emit, params)
    return (localizer, *build_monitor(cell, config, emit))


def run(opts: RunOptions, note: Callable[[str], None] = print, progress=None, trace_out: list | None = None,
        summarize_run: bool = True) -> tuple[dict, list[Path]]:
    """Run one scenario (or, with `opts.live`, the cell's devices) end to end. Returns (summary, recording parts). `progress(t_ns, trace)` is called
    every 10 s of loop time."""
    from firmware_io.clock import ManualClock, MonotonicClock
    from robot_bridge.monitor import MonitorParams
    from robot_bridge.ssm import SsmParams
    from hrc_localizer.runtime.localizer_process import LocalizerProcess
    from hrc_localizer.runtime.loop import CellLoop
    from hrc_localizer.runtime.programs import ScriptedPanda, nominal_cycle_s
    from hrc_localizer.runtime.recording import Recorder
    from hrc_localizer.runtime.robot import SimRobotPort
    from hrc_localizer.runtime.scene import SceneBuilder
    from hrc_localizer.runtime.summary import summarize
    from hrc_localizer.runtime.timing import (LoopClock, RealtimePacer, SimulatedPacer, realtime_setup,
                                              realtime_teardown)

    params = opts.params
    realtime = opts.realtime or opts.live
    inputs = live_inputs(opts) if opts.live else scenario_inputs(opts)
    cell_text, cell, devices, duration_ns, prog = (inputs.cell_text, inputs.cell, inputs.devices,
                                                   inputs.duration_ns, inputs.program)
    est, desc, method_arg = make_estimator(cell, opts.method, opts.model)
    config: dict[str, Any] = {
        "scenario": "live" if opts.live else opts.scenario, "seed": None if opts.live else opts.seed,
        "method_arg": method_arg, "estimator": est.method,
        "estimator_description": desc, "model": opts.model, "duration_s": duration_ns / 1e9,
        "mode": "live" if opts.live else "realtime" if realtime else "simulated", "runtime": params.to_dict(),
        "devices": [_device_dict(c) for c in inputs.device_configs], "monitor": dataclasses.asdict(MonitorParams()),
        "ssm": dataclasses.asdict(SsmParams()), "faults": list(opts.faults),
        "program": {"name": prog.name, "kind": prog.kind, "description": prog.description,
                    "cycle_rad": None if prog.cycle_rad is None else prog.cycle_rad.tolist()},
        "apply_scale": prog.kind == "cycle", "deterministic": est.method in DETERMINISTIC_METHODS,
        "learned_tolerance_m": LEARNED_TOLERANCE_M, "command": sys.argv[1:],
    }
    # the estimator made above is only for the metadata; the pipeline builds its own, as replay will
    sinks = ()
    live = None
    if opts.foxglove:
        from hrc_localizer.runtime.foxglove_live import LiveView
        live = LiveView()
        sinks = (live.sink,)
        note(f"foxglove: serving the recording's topics on ws://{live.host}:{live.port} (localhost only)")
    recorder = Recorder(opts.out, build_metadata(cell_text, config, est), flush_period_ns=params.flush_period_ns,
                        max_bytes=params.max_bytes, chunk_bytes=params.chunk_bytes, sinks=sinks)
    localizer = None
    try:
        # the localizer process starts first: it loads its model while this process builds the rest
        # a pacer whose ticks always land on their deadlines lets the process compute localizer ticks ahead
        exact = not realtime and SimulatedPacer.lands_on_deadlines
        schedule = (params.localizer_period_ns, params.localizer_phase_ns, duration_ns) if exact else None
        localizer = LocalizerProcess((cell_text, config, params, devices), schedule)
        monitor_stage, program, panda = build_monitor(cell, config, recorder.write)
        scene = SceneBuilder(cell, panda, recorder.write) if params.scene_period_ns else None
        localizer.wait_ready()
        if realtime:
            # after every start-up allocation (gc.freeze) and once the helper processes run
            config["realtime_setup"] = realtime_setup((localizer.pid, recorder.pid))
            clock = LoopClock(MonotonicClock())  # loop time 0 = now
            pacer = RealtimePacer(clock, params.spin_ns)
        else:
            clock = ManualClock(0)
            pacer = SimulatedPacer(clock)
        if program is not None:
            robot = SimRobotPort(panda, prog.cycle_rad[0], clock, params.monitor_period_ns)
        else:
            robot = ScriptedPanda(*inputs.joints, t0_ns=clock.now_ns(), cycle_ns=params.monitor_period_ns)
        loop = CellLoop(clock=clock, pacer=pacer, localizer=localizer, monitor=monitor_stage,
                        robot=robot, recorder=recorder, params=params, duration_ns=duration_ns, scene=scene,
                        on_progress=progress)
        # a live run ends with Ctrl-C: the loop finishes its tick, the recording and summary are complete
        previous = signal.signal(signal.SIGINT, lambda *_: loop.stop()) if opts.live else None
        localizer.start(getattr(clock, "origin_ns", 0))  # live devices open now, on the loop's time base
        try:
            trace = loop.run()
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            if realtime:
                realtime_teardown(config["realtime_setup"])
    finally:
        if localizer is not None:
            localizer.close()
        recorder.close()
        if live is not None:
            live.close()
    if trace_out is not None:
        trace_out.append(trace)
    if not summarize_run:
        return {}, recorder.parts
    nominal = nominal_cycle_s(panda, prog.cycle_rad) if prog.kind == "cycle" else None
    meta = {"scenario": config["scenario"], "seed": config["seed"], "method": est.method, "estimator": desc,
            "mode": config["mode"], "recording": [str(p) for p in recorder.parts]}
    if "realtime_setup" in config:  # (applied after the recording's metadata was written)
        meta["realtime_setup"] = config["realtime_setup"]
    summary = summarize(trace, panda=panda, monitor=monitor_stage.monitor, program=program, nominal_cycle_s=nominal,
                        scripted=program is None, meta=meta, robot_faults=len(robot.faults))
    if opts.summary:
        Path(opts.summary).parent.mkdir(parents=True, exist_ok=True)
        Path(opts.summary).write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return summary, recorder.parts


def _device_dict(c) -> dict:
    return {f.name: (dict(getattr(c, f.name)) if f.name == "anchor_map" else getattr(c, f.name))
            for f in dataclasses.fields(c)}
