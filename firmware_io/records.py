"""Sample records handed from the devices to the rest of the system.

Small frozen dataclasses with units in the field names. Times are integer nanoseconds (`t_ns`) on the
clock of whoever timestamped the sample (the source's receive clock in live mode, the log's time in
replay). Mappings inside records are read-only views.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal, Mapping, Union

BaroLocation = Literal["tag", "base"]


def _freeze(mapping: Mapping[str, float] | None) -> Mapping[str, float]:
    return MappingProxyType(dict(mapping or {}))


def reduce_frozen(record) -> tuple:
    """`__reduce__` for frozen dataclasses with read-only mappings (a mappingproxy does not pickle):
    rebuilt from their fields in order, mappings as dicts (records cross to the localizer process)."""
    from dataclasses import fields
    values = (getattr(record, f.name) for f in fields(record))
    return type(record), tuple(dict(v) if isinstance(v, MappingProxyType) else v for v in values)


@dataclass(frozen=True, eq=False)
class RangeFrame:
    """UWB two-way ranges measured at one instant: any subset of anchors.

    `ranges_m` maps anchor id -> raw range in metres (no offset correction applied).
    `rssi_dbm` optionally maps anchor id -> receive power. `seq` is the device sequence number when the
    protocol has one (None otherwise).
    """

    t_ns: int
    ranges_m: Mapping[str, float]
    rssi_dbm: Mapping[str, float] = field(default_factory=dict)
    seq: int | None = None
    source: str = "uwb"

    def __post_init__(self) -> None:
        object.__setattr__(self, "ranges_m", _freeze(self.ranges_m))
        object.__setattr__(self, "rssi_dbm", _freeze(self.rssi_dbm))

    __reduce__ = reduce_frozen


@dataclass(frozen=True)
class ImuSample:
    """One IMU sample. `acc_mps2` is specific force in the sensor frame (gravity included, about +9.81 on
    the axis pointing up at rest); `gyro_radps` the angular rate; `quat_wxyz` the optional attitude,
    sensor to world."""

    t_ns: int
    acc_mps2: tuple[float, float, float]
    gyro_radps: tuple[float, float, float] | None = None
    quat_wxyz: tuple[float, float, float, float] | None = None
    seq: int | None = None
    source: str = "imu"


@dataclass(frozen=True)
class BaroSample:
    """One barometer sample: pressure in pascal, optional temperature in deg C. `location` says which
    barometer: the one on the tag or the fixed base barometer."""

    t_ns: int
    location: BaroLocation
    pressure_pa: float
    temp_c: float | None = None
    seq: int | None = None
    source: str = "baro"


@dataclass(frozen=True)
class TruthSample:
    """Reference position of the tag (motion capture or simulator truth), world frame, metres.
    Never used by estimation; evaluation and the safety summary read it."""

    t_ns: int
    p_m: tuple[float, float, float]


@dataclass(frozen=True)
class SensorStatus:
    """Health of one sensor stream as judged by a watchdog or a source: `state` is one of
    "ok", "stale", "gap", "rate_low", "disconnected"; `detail` says why in words."""

    t_ns: int
    sensor: str
    state: str
    detail: str = ""
    age_ms: float | None = None


SensorRecord = Union[RangeFrame, ImuSample, BaroSample, TruthSample, SensorStatus]
