"""The run spec: everything that decides what a run computes, frozen, versioned, written into every
recording and read back by replay (and by the localizer process, which builds its stage from the very
metadata the recording holds).

    RunSpec
      cell_toml        the cell file text the run used (calibrated offsets included)
      estimator        `methods.EstimatorSpec`: method asked for, estimator, model file and sha256
      devices          the devices' `DeviceConfig`s (port, protocol, anchor_map, ...); none for a run fed
                       parsed records (`run --log`), whose `record_streams` say what the watchdog watches
      integrity        `IntegrityParams` of the integrity monitor after the estimator
      uncertainty      the estimator's `UncertaintyCalibration` (factor, floor, where it came from): the
                       covariance every estimate carries, and the monitor sizes Z_d from, is calibrated by it
      monitor, ssm     robot_bridge's `MonitorParams` and ISO/TS 15066 `SsmParams`
      program          the robot program (`programs.Program`: a waypoint cycle or the scenario's script)
      runtime          `RuntimeParams` (rates, phases, staleness limits, recording)
      robot            which robot ran it ("simulated", or "franka IP INTERFACE") and, for a real robot,
                       where it stood at the start (`robot_start_q_rad`: the program leads in from there);
                       `robot_limit_fraction`: the fraction of the Panda's joint limits it was planned within
      scenario, seed, overrides_json, mode, duration_s, faults, command: what was asked for (provenance,
                       enough to make the run again; replay does not need them to rebuild the pipeline)

Metadata records (MCAP metadata: name -> {key: string}): `cell` {toml}, `run_spec` {version, json}. A
recording whose spec version this code does not know is refused with a clear error, never guessed at.
Version 1 (before the uncertainty calibration) is read with the identity calibration, and versions 1-2
(before `RuntimeParams.monitor_motion`) with the monitor given the bare nominal velocity, versions 1-3
without the `baro_motion` integrity check, versions 1-4 without `height_fit`, versions 1-5 without its z
widening (`widen_above_m`), versions 1-6 with Z_d on the covariance's largest axis (`MonitorParams.z_d_along`
"largest_axis"), versions 1-7 within the Panda's full limits (`robot_limit_fraction` 1): that is what ran.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from firmware_io.config import DeviceConfig
from hrc_localizer.errors import InputError
from hrc_localizer.integrity import IntegrityParams
from hrc_localizer.methods import EstimatorSpec
from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.programs import Program
from hrc_localizer.uncertainty import IDENTITY, UncertaintyCalibration
from robot_bridge.monitor import MonitorParams
from robot_bridge.ssm import SsmParams

RUN_SPEC_VERSION = 8
# 1: no `uncertainty` (the estimator's covariance as it was); 1-2: no `runtime.monitor_motion` (the monitor
# was given the program's bare nominal velocity); 1-3: no `integrity.baro_motion` (the check did not run);
# 1-4: no `integrity.height_fit`; 1-5: `height_fit` without its z widening; 1-6: Z_d on the largest axis;
# 1-7: no `robot_limit_fraction` (the full limits)
READABLE_VERSIONS = (1, 2, 3, 4, 5, 6, 7, 8)
SPEC_RECORD = "run_spec"
CELL_RECORD = "cell"
MODES = ("simulated", "realtime", "live")


def canonical_json(obj: Any) -> str:
    """Canonical JSON for metadata (sorted keys, no spaces)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def _fields(cls, d: Mapping[str, Any], what: str) -> dict[str, Any]:
    """`d` checked against the fields of dataclass `cls`: an unknown or missing key is an error."""
    names = {f.name for f in dataclasses.fields(cls)}
    required = {f.name for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    unknown, missing = sorted(set(d) - names), sorted(required - set(d))
    if unknown or missing:
        raise InputError(f"run spec: {what} has unknown keys {unknown} / lacks {missing}")
    return dict(d)


def _nested(cls, d: Mapping[str, Any], what: str):
    """A (possibly nested) frozen params dataclass from its `dataclasses.asdict` form."""
    import typing
    hints = typing.get_type_hints(cls)
    kwargs = _fields(cls, d, what)
    for name, value in kwargs.items():
        if dataclasses.is_dataclass(hints[name]) and isinstance(value, Mapping):
            kwargs[name] = _nested(hints[name], value, f"{what}.{name}")
    return cls(**kwargs)


def _device_dict(c: DeviceConfig) -> dict[str, Any]:
    return {f.name: (dict(c.anchor_map) if f.name == "anchor_map" else getattr(c, f.name))
            for f in dataclasses.fields(c)}


def _with_old_defaults(d: Mapping[str, Any]) -> dict[str, Any]:
    """The `runtime` table of a spec, with what versions before a field existed ran."""
    runtime = dict(d["runtime"])
    if int(d["version"]) < 3:
        runtime.setdefault("monitor_motion", "nominal")
    return runtime


def _integrity_with_old_defaults(d: Mapping[str, Any]) -> dict[str, Any]:
    """The `integrity` table of a spec; before version 4 the barometer-motion check did not run, before
    version 5 the height-fit check, before version 6 its z widening."""
    integrity = dict(d["integrity"])
    if int(d["version"]) < 4:
        integrity.setdefault("baro_motion", {"enabled": False})
    if int(d["version"]) < 5:
        integrity.setdefault("height_fit", {"enabled": False})
    if int(d["version"]) < 6:
        integrity["height_fit"] = {"widen_above_m": None, **integrity["height_fit"]}
    return integrity


def _monitor_with_old_defaults(d: Mapping[str, Any]) -> dict[str, Any]:
    """The `monitor` table of a spec; before version 7 Z_d was sized on the covariance's largest axis."""
    monitor = dict(d["monitor"])
    if int(d["version"]) < 7:
        monitor.setdefault("z_d_along", "largest_axis")
    return monitor


def _program_dict(p: Program) -> dict[str, Any]:
    return {"name": p.name, "kind": p.kind, "description": p.description,
            "cycle_rad": None if p.cycle_rad is None else p.cycle_rad.tolist()}


def _program(d: Mapping[str, Any]) -> Program:
    d = _fields(Program, d, "program")
    cyc = d["cycle_rad"]
    return Program(d["name"], d["kind"], None if cyc is None else np.asarray(cyc, dtype=float), d.get("description", ""))


@dataclass(frozen=True, eq=False)
class RunSpec:
    """What a run computes (see module doc). `mode` is one of `MODES`; `duration_s` the loop time asked for."""

    cell_toml: str
    estimator: EstimatorSpec
    devices: tuple[DeviceConfig, ...]
    program: Program
    integrity: IntegrityParams = IntegrityParams()
    uncertainty: UncertaintyCalibration = IDENTITY
    monitor: MonitorParams = MonitorParams()
    ssm: SsmParams = SsmParams()
    runtime: RuntimeParams = RuntimeParams()
    scenario: str | None = None
    seed: int | None = None
    mode: str = "simulated"
    duration_s: float = 0.0
    faults: tuple[str, ...] = ()
    overrides_json: str = "{}"
    command: tuple[str, ...] = ()
    record_streams: tuple[str, ...] = ()
    robot: str = "simulated"
    robot_start_q_rad: tuple[float, ...] | None = None
    robot_limit_fraction: float = 1.0
    version: int = RUN_SPEC_VERSION

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"run spec: mode {self.mode!r} is not one of {MODES}")

    @property
    def apply_scale(self) -> bool:
        """True when the monitor's scale drives the robot (a waypoint cycle); the arm scenarios' scripted
        robot ignores it (the scale is still computed and recorded)."""
        return self.program.kind == "cycle"

    def cell(self):
        """The `Cell` parsed from `cell_toml` (the text is the record: what replay has is what runs)."""
        from hrc_localizer.cell import parse_cell
        return parse_cell(self.cell_toml, source="<cell of the run>")

    def to_json(self) -> str:
        return canonical_json({
            "version": self.version, "estimator": dataclasses.asdict(self.estimator),
            "devices": [_device_dict(c) for c in self.devices], "program": _program_dict(self.program),
            "integrity": dataclasses.asdict(self.integrity), "uncertainty": dataclasses.asdict(self.uncertainty),
            "monitor": dataclasses.asdict(self.monitor), "ssm": dataclasses.asdict(self.ssm),
            "runtime": self.runtime.to_dict(), "scenario": self.scenario, "seed": self.seed, "mode": self.mode,
            "duration_s": self.duration_s, "faults": list(self.faults), "overrides_json": self.overrides_json, "command": list(self.command),
            "record_streams": list(self.record_streams), "robot": self.robot,
            "robot_start_q_rad": None if self.robot_start_q_rad is None else list(self.robot_start_q_rad),
            "robot_limit_fraction": self.robot_limit_fraction})

    def to_metadata(self) -> dict[str, dict[str, str]]:
        """The spec's MCAP metadata records: `cell` and `run_spec`."""
        return {CELL_RECORD: {"toml": self.cell_toml},
                SPEC_RECORD: {"version": str(self.version), "json": self.to_json()}}

    @classmethod
    def from_metadata(cls, metadata: Mapping[str, Mapping[str, str]], source: str = "<recording>") -> "RunSpec":
        """The spec of a recording's metadata records; `InputError` when they are absent, of an unknown
        version, or malformed."""
        rec = metadata.get(SPEC_RECORD)
        cell = metadata.get(CELL_RECORD, {}).get("toml")
        if rec is None or cell is None:
            raise InputError(f"no '{SPEC_RECORD}' and '{CELL_RECORD}' metadata: not a recording of this runtime "
                             "(or one made before run specs were recorded)", file=source)
        if rec.get("version") not in {str(v) for v in READABLE_VERSIONS}:
            raise InputError(f"run spec version {rec.get('version')!r}: this hrc-localizer replays versions "
                             f"{', '.join(map(str, READABLE_VERSIONS))}", file=source)
        try:
            d = json.loads(rec["json"])
            return cls(
                cell_toml=cell,
                estimator=EstimatorSpec(**_fields(EstimatorSpec, d["estimator"], "estimator")),
                devices=tuple(DeviceConfig(**_fields(DeviceConfig, c, "device")) for c in d["devices"]),
                program=_program(d["program"]),
                integrity=_nested(IntegrityParams, _integrity_with_old_defaults(d), "integrity"),
                uncertainty=(UncertaintyCalibration(**_fields(UncertaintyCalibration, d["uncertainty"], "uncertainty"))
                             if int(d["version"]) >= 2 else IDENTITY),
                monitor=MonitorParams(**_fields(MonitorParams, _monitor_with_old_defaults(d), "monitor")),
                ssm=SsmParams(**_fields(SsmParams, d["ssm"], "ssm")),
                runtime=RuntimeParams(**_fields(RuntimeParams, _with_old_defaults(d), "runtime")),
                scenario=d["scenario"], seed=d["seed"], mode=d["mode"], duration_s=float(d["duration_s"]),
                faults=tuple(d["faults"]), overrides_json=d["overrides_json"], command=tuple(d["command"]), record_streams=tuple(d["record_streams"]),
                robot=d["robot"], robot_start_q_rad=None if d["robot_start_q_rad"] is None else tuple(d["robot_start_q_rad"]),
                robot_limit_fraction=float(d["robot_limit_fraction"]) if int(d["version"]) >= 8 else 1.0,
                version=int(d["version"]))
        except InputError as exc:
            raise InputError(exc.problem, file=source) from None
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"malformed run spec ({type(exc).__name__}: {exc})", file=source) from None
