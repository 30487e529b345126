"""The cell file (docs/formats.md section 1): anchors, barometers, robot base pose, devices.

`load_cell(path)` reads and validates it once into a frozen `Cell`; every problem is an `InputError` that
names the file and the key. `Cell.to_toml()` writes it back (used by `calibrate` and by MCAP metadata).
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from firmware_io.config import ConfigError, DeviceConfig
from hrc_localizer.errors import InputError
from robot_bridge.panda_model import DEFAULT_BASE_POSITION_M, DEFAULT_BASE_RPY_DEG

ANCHOR_ID = re.compile(r"^[A-Za-z0-9_-]+$")
DEFAULT_RANGE_SD_M = 0.10  # LOS ranging sd before calibration (docs/facts.md, UWB ranging: 0.05-0.15 m)
MAX_TAG_OFFSET_M = 25.0    # two MS5611 (absolute accuracy +-1.5 mbar each) differ by at most 3 mbar: 25 m
# A learned model matches a cell when every anchor is within this distance of the one it was trained for.
ANCHOR_MATCH_TOLERANCE_M = 0.05
# A robot base farther than this outside the cell ([room], or the anchors' extent) is a typo (a unit or a
# frame), not a cell: the robot shares the anchors' room with the worker, whose hand the anchors must see.
ROBOT_OUTSIDE_CELL_TOLERANCE_M = 5.0
# Anchors on one line must spread along it by at least this (m, rms about their centre) to fix a tag.
MIN_LINE_SPREAD_M = 0.2


@dataclass(frozen=True)
class Anchor:
    """One UWB anchor: world position (m), the constant range offset subtracted from every raw range (m),
    the offset's standard deviation from calibration and the anchor's LOS range noise sd (m)."""

    id: str
    position_m: tuple[float, float, float]
    range_offset_m: float = 0.0
    range_offset_sd_m: float | None = None
    range_sd_m: float = DEFAULT_RANGE_SD_M


@dataclass(frozen=True)
class BarometerConfig:
    """`base_height_m`: world z of the fixed base barometer (None: no base barometer).
    `start_height_m`: single-barometer mode, the tag's height during the first second of a log.
    `tag_offset_m`: dual mode, how much higher the tag barometer reads than it is, relative to the base
    barometer (m; subtracted from every referenced tag height). Two MS5611 can differ by up to 3 mbar
    (25 m) before they are zeroed; `calibrate` measures it against the truth (motion capture or still
    points) and writes it when it exceeds what a zeroed pair has."""

    base_height_m: float | None = None
    start_height_m: float | None = None
    tag_offset_m: float = 0.0


@dataclass(frozen=True)
class RobotConfig:
    """Panda base (panda_link0) pose in the world frame: position (m) and roll, pitch, yaw (deg).
    `limit_fraction`: the fraction in (0, 1] of the Panda's joint velocity, acceleration and jerk limits the
    robot is planned within (its stops included); None: 1 for the simulated Panda and
    `REAL_ROBOT_LIMIT_FRACTION` (0.9) on a real one (docs/robot_bridge.md, "Limits on a real robot")."""

    base_position_m: tuple[float, float, float] = DEFAULT_BASE_POSITION_M
    base_rpy_deg: tuple[float, float, float] = DEFAULT_BASE_RPY_DEG
    limit_fraction: float | None = None


@dataclass(frozen=True)
class RoomBox:
    """The cell's volume, world frame: opposite corners `min_m` < `max_m` (m) of an axis-aligned box."""

    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]


# the most a fitted `[covariance]` factor may narrow the models' covariance: by half in sd, a quarter in
# variance (a cell file asking for more is refused; a fit wanting more is capped)
MIN_COVARIANCE_FACTOR = 0.5


@dataclass(frozen=True)
class CovarianceFit:
    """`[covariance]`, written by `calibrate`: the recommended estimator's covariance in this cell is
    multiplied by `factor`^2, the factor that put the calibration log's true positions inside the 95 %
    ellipsoid on 95 % of its ticks (below 1 only where more than 98 % were inside without it, and never
    below `MIN_COVARIANCE_FACTOR`; `hrc_localizer.covariance_fit`). `fitted_on`: which log and what was
    measured there (provenance, free text)."""

    factor: float
    fitted_on: str = ""


@dataclass(frozen=True)
class Cell:
    name: str
    anchors: tuple[Anchor, ...]
    barometer: BarometerConfig = BarometerConfig()
    robot: RobotConfig | None = None
    room: RoomBox | None = None  # [room]: the cell's volume, when the file gives it
    devices: tuple[DeviceConfig, ...] = ()  # serial devices for live mode ([devices.<name>] tables)
    covariance: CovarianceFit | None = None  # [covariance]: the fitted covariance factor, when calibrated
    source: str = field(default="", compare=False)  # file the cell was read from (for messages)

    @property
    def anchor_ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.anchors)

    def anchor(self, anchor_id: str) -> Anchor:
        for a in self.anchors:
            if a.id == anchor_id:
                return a
        raise KeyError(anchor_id)

    def positions_m(self) -> np.ndarray:
        """(N, 3) anchor positions in `anchor_ids` order."""
        return np.array([a.position_m for a in self.anchors], dtype=float)

    @property
    def room_side(self):
        """The `anchor_line.RoomSide` of anchors on one line (the loader has checked that the room gives
        it); None for anchors that span the horizontal plane."""
        from hrc_localizer.anchor_line import horizontally_collinear, room_side
        p = self.positions_m()
        if self.room is None or not horizontally_collinear(p):
            return None
        return room_side(p, self.room.min_m, self.room.max_m)[0]

    def is_coplanar(self, tol_m: float = 0.15) -> bool:
        """True when all anchors lie within `tol_m` of one plane (z then poorly observable from UWB)."""
        p = self.positions_m()
        if len(p) < 4:
            return True
        centred = p - p.mean(axis=0)
        return float(np.linalg.svd(centred, compute_uv=False)[-1]) / math.sqrt(len(p)) < tol_m

    def with_offsets(self, offsets: Mapping[str, tuple[float, float, float]]) -> "Cell":
        """A copy with calibrated (offset_m, offset_sd_m, range_sd_m) per anchor id."""
        anchors = []
        for a in self.anchors:
            if a.id in offsets:
                off, off_sd, sd = offsets[a.id]
                a = replace(a, range_offset_m=off, range_offset_sd_m=off_sd, range_sd_m=sd)
            anchors.append(a)
        return replace(self, anchors=tuple(anchors))

    def to_toml(self) -> str:
        lines = [f"name = {_toml_str(self.name)}", ""]
        for a in self.anchors:
            lines.append(f"[anchors.{a.id}]")
            lines.append(f"position_m = {_toml_list(a.position_m)}")
            if a.range_offset_m != 0.0 or a.range_offset_sd_m is not None:
                lines.append(f"range_offset_m = {a.range_offset_m:.4f}")
            if a.range_offset_sd_m is not None:
                lines.append(f"range_offset_sd_m = {a.range_offset_sd_m:.4f}")
            if a.range_sd_m != DEFAULT_RANGE_SD_M:
                lines.append(f"range_sd_m = {a.range_sd_m:.4f}")
            lines.append("")
        b = self.barometer
        if b.base_height_m is not None or b.start_height_m is not None:
            lines.append("[barometer]")
            if b.base_height_m is not None:
                lines.append(f"base_height_m = {b.base_height_m!r}")
            if b.start_height_m is not None:
                lines.append(f"start_height_m = {b.start_height_m!r}")
            if b.tag_offset_m != 0.0:
                lines.append(f"tag_offset_m = {b.tag_offset_m:.4f}")
            lines.append("")
        if self.room is not None:
            lines += ["[room]", f"min_m = {_toml_list(self.room.min_m)}", f"max_m = {_toml_list(self.room.max_m)}", ""]
        if self.robot is not None:
            lines += ["[robot]", f"base_position_m = {_toml_list(self.robot.base_position_m)}",
                      f"base_rpy_deg = {_toml_list(self.robot.base_rpy_deg)}"]
            if self.robot.limit_fraction is not None:
                lines.append(f"limit_fraction = {self.robot.limit_fraction!r}")
            lines.append("")
        if self.covariance is not None:
            lines += ["[covariance]", f"factor = {self.covariance.factor:.4f}",
                      f"fitted_on = {_toml_str(self.covariance.fitted_on)}", ""]
        for d in self.devices:
            lines += [f"[devices.{d.name}]", f"port = {_toml_str(d.port)}", f"baud = {d.baud}",
                      f"protocol = {_toml_str(d.protocol)}"]
            if d.location is not None:
                lines.append(f"location = {_toml_str(d.location)}")
            if d.anchor_map:
                lines.append("anchor_map = { " + ", ".join(f"{_toml_str(k)} = {_toml_str(v)}" for k, v in d.anchor_map.items()) + " }")
            for key in ("read_timeout_s", "reconnect_s", "read_size", "latency_s"):
                if getattr(d, key) != _DEVICE_DEFAULTS[key]:
                    lines.append(f"{key} = {getattr(d, key)!r}")
            lines.append("")
        return "\n".join(lines)


_DEVICE_DEFAULTS = {f.name: f.default for f in dataclasses.fields(DeviceConfig)}


def _toml_str(s: str) -> str:
    """A TOML basic string: JSON's escapes (quotes, backslash, control characters) are valid TOML."""
    return json.dumps(s, ensure_ascii=False)


def _toml_list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


# --- parsing -------------------------------------------------------------------------------------------

def load_cell(path: str | Path) -> Cell:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such cell file", file=path) from None
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    return parse_cell(text, source=str(path))


def parse_cell(text: str, source: str = "<cell>") -> Cell:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", file=source) from None
    p = _Parser(source)
    p.check_keys(doc, {"name", "anchors", "barometer", "robot", "room", "devices", "covariance"}, "")
    name = p.string(doc, "name", "", default="cell")
    anchors = p.anchors(doc.get("anchors"))
    barometer = p.barometer(doc.get("barometer", {}))
    robot = p.robot(doc["robot"]) if "robot" in doc else None
    room = p.room(doc["room"]) if "room" in doc else None
    devices = p.devices(doc.get("devices", {}))
    covariance = p.covariance(doc["covariance"]) if "covariance" in doc else None
    cell = Cell(name=name, anchors=anchors, barometer=barometer, robot=robot, room=room, devices=devices,
                covariance=covariance, source=source)
    _check_geometry(cell, source)
    _check_robot_inside(cell, source)
    _check_anchor_maps(cell, source)
    return cell


def _check_geometry(cell: Cell, source: str) -> None:
    """Anchors spread in the horizontal plane localise anywhere. Anchors on one line (seen from above) fix a
    tag only up to its mirror image in the vertical plane through the line: they are accepted with a
    `[room]` box on one side of the line, which says which image is real, and a base barometer, since the
    height the ranges cannot give must come from it (hrc_localizer/anchor_line.py)."""
    from hrc_localizer.anchor_line import horizontally_collinear, room_side
    p = cell.positions_m()
    if not horizontally_collinear(p):
        return
    spread = float(np.linalg.svd(p[:, :2] - p[:, :2].mean(axis=0), compute_uv=False)[0]) / math.sqrt(len(p))
    problem = "anchors are (nearly) collinear in the horizontal plane"
    if spread < MIN_LINE_SPREAD_M:
        raise InputError(f"{problem}, one above another: they cannot localise a tag", file=source, key="anchors")
    if cell.room is None:
        raise InputError(f"{problem}: they see a tag and its mirror image across their line alike; add a [room] "
                         "box on one side of the line (the wall's inside) and a base barometer, or an anchor off "
                         "the line", file=source, key="anchors")
    side, why = room_side(p, cell.room.min_m, cell.room.max_m)
    if side is None:
        raise InputError(f"{problem}: {why}", file=source, key="room")
    if cell.barometer.base_height_m is None:
        raise InputError(f"{problem}: the tag's height must come from the barometers; give "
                         "barometer.base_height_m (a base barometer)", file=source, key="barometer")


def _check_anchor_maps(cell: Cell, source: str) -> None:
    """An anchor_map naming an anchor the cell does not have would drop that anchor's ranges silently."""
    for d in cell.devices:
        unknown = sorted(set(d.anchor_map.values()) - set(cell.anchor_ids))
        if unknown:
            raise InputError(f"maps to anchor(s) {', '.join(unknown)} that the cell does not have "
                             f"(anchors: {', '.join(cell.anchor_ids)})", file=source, key=f"devices.{d.name}.anchor_map")


def _check_robot_inside(cell: Cell, source: str) -> None:
    if cell.robot is None:
        return
    if cell.room is not None:
        lo, hi = np.array(cell.room.min_m), np.array(cell.room.max_m)
    else:
        p = cell.positions_m()
        lo, hi = p.min(axis=0), p.max(axis=0)
        lo[2], hi[2] = min(lo[2], 0.0), max(hi[2], 0.0)
    base = np.array(cell.robot.base_position_m)
    outside = float(np.max(np.maximum(lo - base, base - hi)))
    if outside > ROBOT_OUTSIDE_CELL_TOLERANCE_M:
        where = "the [room] box" if cell.room is not None else "the anchors' extent"
        raise InputError(f"robot base {base.tolist()} is {outside:.2f} m outside {where}: check the units (m) and "
                         "the frame", file=source, key="robot.base_position_m")


class _Parser:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> InputError:
        return InputError(problem, file=self.source, key=key)

    def check_keys(self, table: Mapping[str, Any], allowed: set[str], prefix: str) -> None:
        for k in table:
            if k not in allowed:
                full = f"{prefix}.{k}" if prefix else k
                raise self.fail(full, f"unknown key (allowed here: {', '.join(sorted(allowed))})")

    def table(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(key, "must be a table")
        return value

    def number(self, table: Mapping[str, Any], k: str, prefix: str, default: float | None = None,
               minimum: float | None = None) -> float | None:
        full = f"{prefix}.{k}"
        if k not in table:
            return default
        v = table[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(full, f"must be a finite number, got {v!r}")
        if minimum is not None and v < minimum:
            raise self.fail(full, f"must be >= {minimum}, got {v!r}")
        return float(v)

    def vector3(self, table: Mapping[str, Any], k: str, prefix: str, required: bool) -> tuple[float, float, float] | None:
        full = f"{prefix}.{k}"
        if k not in table:
            if required:
                raise self.fail(full, "missing (three numbers, metres)")
            return None
        v = table[k]
        if (not isinstance(v, list) or len(v) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
            raise self.fail(full, f"must be a list of three finite numbers, got {v!r}")
        return (float(v[0]), float(v[1]), float(v[2]))

    def string(self, table: Mapping[str, Any], k: str, prefix: str, default: str | None = None) -> str:
        full = f"{prefix}.{k}" if prefix else k
        if k not in table:
            if default is None:
                raise self.fail(full, "missing")
            return default
        if not isinstance(table[k], str):
            raise self.fail(full, f"must be a string, got {table[k]!r}")
        return table[k]

    def anchors(self, value: Any) -> tuple[Anchor, ...]:
        if value is None:
            raise self.fail("anchors", "missing: the cell needs at least 3 [anchors.<ID>] tables")
        table = self.table(value, "anchors")
        anchors = []
        for anchor_id, entry in table.items():
            prefix = f"anchors.{anchor_id}"
            if not ANCHOR_ID.match(anchor_id):
                raise self.fail(prefix, "anchor ids are letters, digits, '_' or '-'")
            entry = self.table(entry, prefix)
            self.check_keys(entry, {"position_m", "range_offset_m", "range_offset_sd_m", "range_sd_m"}, prefix)
            anchors.append(Anchor(
                id=anchor_id,
                position_m=self.vector3(entry, "position_m", prefix, required=True),
                range_offset_m=self.number(entry, "range_offset_m", prefix, default=0.0),
                range_offset_sd_m=self.number(entry, "range_offset_sd_m", prefix, minimum=0.0),
                range_sd_m=self.number(entry, "range_sd_m", prefix, default=DEFAULT_RANGE_SD_M, minimum=1e-4),
            ))
        if len(anchors) < 3:
            raise self.fail("anchors", f"needs at least 3 anchors, found {len(anchors)}")
        return tuple(anchors)

    def barometer(self, value: Any) -> BarometerConfig:
        table = self.table(value, "barometer")
        self.check_keys(table, {"base_height_m", "start_height_m", "tag_offset_m"}, "barometer")
        offset = self.number(table, "tag_offset_m", "barometer", default=0.0)
        if abs(offset) > MAX_TAG_OFFSET_M:
            raise self.fail("barometer.tag_offset_m", f"{offset!r} m is more than two MS5611 can differ "
                            f"(+-1.5 mbar each: at most {MAX_TAG_OFFSET_M:g} m between them)")
        return BarometerConfig(base_height_m=self.number(table, "base_height_m", "barometer"),
                               start_height_m=self.number(table, "start_height_m", "barometer"), tag_offset_m=offset)

    def robot(self, value: Any) -> RobotConfig:
        table = self.table(value, "robot")
        self.check_keys(table, {"base_position_m", "base_rpy_deg", "limit_fraction"}, "robot")
        default = RobotConfig()
        fraction = self.number(table, "limit_fraction", "robot")
        if fraction is not None and not 0.0 < fraction <= 1.0:
            raise self.fail("robot.limit_fraction", f"must be in (0, 1] (a fraction of the Panda's joint limits), "
                            f"got {fraction!r}")
        return RobotConfig(
            base_position_m=self.vector3(table, "base_position_m", "robot", required=False) or default.base_position_m,
            base_rpy_deg=self.vector3(table, "base_rpy_deg", "robot", required=False) or default.base_rpy_deg,
            limit_fraction=fraction)

    def room(self, value: Any) -> RoomBox:
        table = self.table(value, "room")
        self.check_keys(table, {"min_m", "max_m"}, "room")
        lo = self.vector3(table, "min_m", "room", required=True)
        hi = self.vector3(table, "max_m", "room", required=True)
        if not all(a < b for a, b in zip(lo, hi)):
            raise self.fail("room", f"min_m {list(lo)} must be below max_m {list(hi)} on every axis")
        return RoomBox(lo, hi)

    def covariance(self, value: Any) -> CovarianceFit:
        table = self.table(value, "covariance")
        self.check_keys(table, {"factor", "fitted_on"}, "covariance")
        if "factor" not in table:
            raise self.fail("covariance.factor", f"missing (a number >= {MIN_COVARIANCE_FACTOR})")
        return CovarianceFit(self.number(table, "factor", "covariance", minimum=MIN_COVARIANCE_FACTOR),
                             self.string(table, "fitted_on", "covariance", default=""))

    def devices(self, value: Any) -> tuple[DeviceConfig, ...]:
        """`[devices.<name>]` tables: port, baud, protocol (+ optional keys of firmware_io's DeviceConfig)."""
        table = self.table(value, "devices")
        out = []
        for name, entry in table.items():
            try:
                out.append(DeviceConfig.from_table(name, self.table(entry, f"devices.{name}")))
            except (ConfigError, TypeError, ValueError) as exc:
                raise self.fail(f"devices.{name}", str(exc)) from None
        return tuple(out)
