"""Where a run's data comes from: `RunOptions` (what was asked for) -> `RunInputs` (the frozen `RunSpec`
and the devices that deliver the data: a simulated scenario's bytes, a CSV log's records, or the cell's
serial devices). Shared by `run` (session), headless runs and campaigns."""
from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrc_localizer.runtime.params import RuntimeParams
from robot_bridge.monitor import MonitorParams
from robot_bridge.ssm import SsmParams
from hrc_localizer.runtime.spec import RunSpec


@dataclass
class RunOptions:
    """Everything `run` was asked for (the command line, parsed). `overrides`: simulator parameters by key
    path (`scenarios.simulate`'s keyword overrides, e.g. {"worker__facing_deg": 10}), for randomised runs."""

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
    overrides: dict[str, Any] = field(default_factory=dict)
    robot: str = "sim"  # "sim": the simulated Panda; "franka": a real Panda at robot_ip (pylibfranka)
    robot_ip: str | None = None
    robot_interface: str = "position"  # the Franka control interface: "position" or "velocity"
    uncertainty: str | None = None  # calibration file (None: the shipped one; "none": uncalibrated)
    monitor_parts: str = "closest"  # MonitorParams.parts: the robot parts the monitor holds to their own S_p
    z_d_along: str = "largest_axis"  # MonitorParams.z_d_along: what Z_d bounds (the whole error, or along the normal)

    @property
    def mode(self) -> str:
        """A real robot runs in real time, whatever the sensors are."""
        return "live" if self.live else "realtime" if self.realtime or self.robot == "franka" else "simulated"


# a live run without --duration runs until Ctrl-C (or this long)
LIVE_UNTIL_STOPPED_NS = 10 * 365 * 24 * 3600 * 10**9


@dataclass
class RunInputs:
    """A run's spec and where its data comes from: the devices (`SimulatedDevices`, or a `LiveDeviceSpec`
    opened in the localizer process), loop time to run (ns) and, for the scripted arm scenarios, their
    joint trajectory (t_s, q_rad)."""

    spec: RunSpec
    devices: Any
    duration_ns: int
    joints: Any = None


HAND_STREAMS = frozenset({"uwb", "imu", "baro_tag"})  # the streams the hand's position is estimated from


def sensing_latency_s(devices) -> float:
    """The largest transport latency (s) of the devices feeding the hand's estimate: the monitor adds it to
    the hand's age and to T_r (`SsmParams.sensing_latency_s`); 0 without such devices."""
    return max((d.latency_s for d in devices if HAND_STREAMS & set(d.streams)), default=0.0)


def _spec(opts: RunOptions, cell, devices, program, duration_ns: int) -> RunSpec:
    from hrc_localizer import methods
    estimator = methods.resolve(opts.method, cell, opts.model)
    return RunSpec(cell_toml=cell.to_toml(), estimator=estimator,
                   uncertainty=methods.uncertainty(estimator, opts.uncertainty, opts.z_d_along),
                   devices=tuple(devices), program=program, runtime=opts.params,
                   ssm=SsmParams(sensing_latency_s=sensing_latency_s(devices or cell.devices)),
                   monitor=MonitorParams(parts=opts.monitor_parts, z_d_along=opts.z_d_along),
                   scenario="live" if opts.live else opts.scenario, seed=None if opts.live else opts.seed,
                   mode=opts.mode, duration_s=duration_ns / 1e9, faults=tuple(opts.faults),
                   overrides_json=json.dumps(opts.overrides, sort_keys=True), command=tuple(sys.argv[1:]),
                   robot="simulated" if opts.robot == "sim" else f"{opts.robot} {opts.robot_ip} {opts.robot_interface}",
                   robot_limit_fraction=robot_limit_fraction(cell, opts.robot))


def robot_limit_fraction(cell, robot: str) -> float:
    """The fraction of the Panda's joint limits the run plans within: the cell's `[robot] limit_fraction`,
    else the full limits for the simulated Panda and `REAL_ROBOT_LIMIT_FRACTION` for a real one (whose
    commands need a margin below the limits it enforces)."""
    from robot_bridge.panda_model import REAL_ROBOT_LIMIT_FRACTION
    if cell.robot is not None and cell.robot.limit_fraction is not None:
        return cell.robot.limit_fraction
    return 1.0 if robot == "sim" else REAL_ROBOT_LIMIT_FRACTION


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
    overrides = dict(opts.overrides)
    if opts.duration_s is not None:
        overrides["duration_s"] = float(opts.duration_s)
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
    from hrc_localizer.sensor_log import read_sensor_log
    cell = _cell_with_robot(opts, "a log-driven run")
    log = read_sensor_log(opts.log, cell)
    return records_inputs(opts, cell, log.records, f"log {Path(opts.log).name}")


def records_inputs(opts: RunOptions, cell, records, name: str) -> RunInputs:
    """Time-ordered sensor records (truth included) of `cell` as a run's input, as `log_inputs` makes of a
    CSV log; `name` says where they came from. Any values a record can hold go in (a CSV log cannot hold a
    NaN, an in-process attack can)."""
    from firmware_io.records import BaroSample, ImuSample, RangeFrame
    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime.devices import LogDevices
    from hrc_localizer.runtime.programs import program_for

    if not records:
        raise InputError(f"{name}: no records")
    devices = LogDevices(records, origin_ns=records[0].t_ns)
    span_ns = devices.end_ns + opts.params.localizer_period_ns
    duration_ns = span_ns if opts.duration_s is None else min(span_ns, int(round(opts.duration_s * 1e9)))
    present = {type(r) for r in records}
    bases = {r.location for r in records if isinstance(r, BaroSample)}
    streams = tuple(s for s, there in (("uwb", RangeFrame in present), ("imu", ImuSample in present),
                                       ("baro_tag", "tag" in bases), ("baro_base", "base" in bases)) if there)
    spec = _spec(opts, cell, (), program_for("log"), duration_ns)
    return RunInputs(dataclasses.replace(spec, scenario=name, seed=None, record_streams=streams), devices,
                     duration_ns)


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


def inputs_for(opts: RunOptions) -> RunInputs:
    """The inputs of a live, log-driven or simulated run."""
    return live_inputs(opts) if opts.live else log_inputs(opts) if opts.log else scenario_inputs(opts)
