"""Fault injection into a sensor record stream, for integrity and safety tests.

`inject(records, fault, start_s, end_s)` rewrites the records a fault applies to whose time lies in
[start_s, end_s) (seconds on the records' clock) and passes every other record through unchanged. Faults
are small objects: `rewrite(record)` returns the damaged record (or the record itself), `watch(record)` sees
the records before the window (a frozen sensor repeats what it said last). Deterministic: no clock, no
randomness. The result can be written as a CSV log (`sensor_log.write_sensor_log`) for `run --log`.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Iterable, Mapping, Protocol, Sequence

import numpy as np

from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorRecord, TruthSample
from hrc_localizer.cell import Cell
from hrc_localizer.height import height_to_pressure_pa, pressure_to_height_m


class Fault(Protocol):
    def watch(self, record: SensorRecord) -> None: ...

    def rewrite(self, record: SensorRecord) -> SensorRecord: ...


def inject(records: Iterable[SensorRecord], fault: Fault, start_s: float, end_s: float = math.inf) -> list[SensorRecord]:
    start_ns = int(round(start_s * 1e9))
    end_ns = math.inf if end_s == math.inf else int(round(end_s * 1e9))
    out = []
    for r in records:
        if r.t_ns < start_ns:
            fault.watch(r)
            out.append(r)
        elif r.t_ns < end_ns:
            out.append(fault.rewrite(r))
        else:
            out.append(r)
    return out


def _with_ranges(frame: RangeFrame, ranges_m: Mapping[str, float]) -> RangeFrame:
    return RangeFrame(frame.t_ns, ranges_m, frame.rssi_dbm, frame.seq, frame.source)


class _RangeFault:
    """Base for faults that rewrite each range frame's values."""

    def watch(self, record: SensorRecord) -> None:
        pass

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        if isinstance(record, RangeFrame):
            return _with_ranges(record, self.ranges(record))
        return record

    def ranges(self, frame: RangeFrame) -> dict[str, float]:
        raise NotImplementedError


class RangeValue(_RangeFault):
    """Every range reads `value_m` (1e9, a negative, 0, 62 m, NaN: what a broken module sends)."""

    def __init__(self, value_m: float) -> None:
        self.value_m = value_m

    def ranges(self, frame: RangeFrame) -> dict[str, float]:
        return {a: self.value_m for a in frame.ranges_m}


class FrozenRanges(_RangeFault):
    """Every anchor keeps reporting the last range it reported before the window."""

    def __init__(self) -> None:
        self.last: dict[str, float] = {}

    def watch(self, record: SensorRecord) -> None:
        if isinstance(record, RangeFrame):
            self.last.update(record.ranges_m)

    def ranges(self, frame: RangeFrame) -> dict[str, float]:
        return {a: self.last.get(a, v) for a, v in frame.ranges_m.items()}


class RangesFromPoint(_RangeFault):
    """Ranges consistent with a tag at `point_m` instead of where it is: each range moved by the difference
    of the anchor's distances to the point and to the true tag (the newest `TruthSample` before it), so it
    keeps its noise, NLOS bias and offset. Needs truth in the stream (the simulator's records have it)."""

    def __init__(self, cell: Cell, point_m: Sequence[float]) -> None:
        self.point_m = np.asarray(point_m, float)
        self.anchor_m = {a.id: np.asarray(a.position_m, float) for a in cell.anchors}
        self.truth_m: np.ndarray | None = None

    def watch(self, record: SensorRecord) -> None:
        if isinstance(record, TruthSample):
            self.truth_m = np.asarray(record.p_m, float)

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        self.watch(record)
        return super().rewrite(record)

    def ranges(self, frame: RangeFrame) -> dict[str, float]:
        if self.truth_m is None:
            raise ValueError("RangesFromPoint needs TruthSample records before the first range it moves")
        return {a: v + float(np.linalg.norm(self.point_m - self.anchor_m[a]) - np.linalg.norm(self.truth_m - self.anchor_m[a]))
                if a in self.anchor_m else v for a, v in frame.ranges_m.items()}


class SwappedAnchors(_RangeFault):
    """The ranges of anchors `a` and `b` under each other's id (a miswired `anchor_map`)."""

    def __init__(self, a: str, b: str) -> None:
        self.swap = {a: b, b: a}

    def ranges(self, frame: RangeFrame) -> dict[str, float]:
        return {self.swap.get(k, k): v for k, v in frame.ranges_m.items()}


class ImuValue:
    """IMU samples with acceleration `acc_mps2` (and angular rate `gyro_radps` when given)."""

    def __init__(self, acc_mps2: Sequence[float], gyro_radps: Sequence[float] | None = None) -> None:
        self.acc = tuple(float(v) for v in acc_mps2)
        self.gyro = None if gyro_radps is None else tuple(float(v) for v in gyro_radps)

    def watch(self, record: SensorRecord) -> None:
        pass

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        if not isinstance(record, ImuSample):
            return record
        return replace(record, acc_mps2=self.acc, gyro_radps=self.gyro if self.gyro is not None else record.gyro_radps)


class FrozenImu:
    """The IMU keeps sending its last sample before the window (with the new times)."""

    def __init__(self) -> None:
        self.last: ImuSample | None = None

    def watch(self, record: SensorRecord) -> None:
        if isinstance(record, ImuSample):
            self.last = record

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        if isinstance(record, ImuSample) and self.last is not None:
            return replace(self.last, t_ns=record.t_ns, seq=record.seq)
        return record


def _raised(record: BaroSample, height_m: float) -> BaroSample:
    """The sample with the pressure of a barometer `height_m` higher."""
    return replace(record, pressure_pa=height_to_pressure_pa(pressure_to_height_m(record.pressure_pa) + height_m))


class BaroStep:
    """The `location` barometer reads as if it were `height_m` higher (+83 m: a pressure 1 kPa low)."""

    def __init__(self, height_m: float, location: str = "tag") -> None:
        self.height_m, self.location = height_m, location

    def watch(self, record: SensorRecord) -> None:
        pass

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        if isinstance(record, BaroSample) and record.location == self.location:
            return _raised(record, self.height_m)
        return record


class BaroDrift:
    """The `location` barometer reads as if it climbed at `rate_mps` from the window's first sample (a tag
    barometer warming on the hand drifts against the base one; 1 Pa/min is about 1.4 mm/s)."""

    def __init__(self, rate_mps: float, location: str = "tag") -> None:
        self.rate_mps, self.location = rate_mps, location
        self._t0_ns: int | None = None

    def watch(self, record: SensorRecord) -> None:
        pass

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        if not (isinstance(record, BaroSample) and record.location == self.location):
            return record
        if self._t0_ns is None:
            self._t0_ns = record.t_ns
        return _raised(record, self.rate_mps * (record.t_ns - self._t0_ns) * 1e-9)


class SwappedBaros:
    """The tag and base barometers' locations exchanged (a device table or its ports miswired): the fused
    height becomes the hand mirrored through the base barometer's height."""

    def watch(self, record: SensorRecord) -> None:
        pass

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        if isinstance(record, BaroSample):
            return replace(record, location="base" if record.location == "tag" else "tag")
        return record


class FrozenBaro:
    """The `location` barometer keeps reporting its last pressure before the window."""

    def __init__(self, location: str = "tag") -> None:
        self.location = location
        self.last: float | None = None

    def watch(self, record: SensorRecord) -> None:
        if isinstance(record, BaroSample) and record.location == self.location:
            self.last = record.pressure_pa

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        if isinstance(record, BaroSample) and record.location == self.location and self.last is not None:
            return replace(record, pressure_pa=self.last)
        return record


class NanValues:
    """Every value of the chosen kinds ("ranges", "imu", "baro") is NaN."""

    KINDS = ("ranges", "imu", "baro")

    def __init__(self, kinds: Sequence[str] = KINDS) -> None:
        unknown = set(kinds) - set(self.KINDS)
        if unknown:
            raise ValueError(f"unknown kinds {sorted(unknown)} (known: {', '.join(self.KINDS)})")
        self.kinds = set(kinds)

    def watch(self, record: SensorRecord) -> None:
        pass

    def rewrite(self, record: SensorRecord) -> SensorRecord:
        nan = math.nan
        if isinstance(record, RangeFrame) and "ranges" in self.kinds:
            return _with_ranges(record, {a: nan for a in record.ranges_m})
        if isinstance(record, ImuSample) and "imu" in self.kinds:
            return replace(record, acc_mps2=(nan, nan, nan),
                           gyro_radps=None if record.gyro_radps is None else (nan, nan, nan))
        if isinstance(record, BaroSample) and "baro" in self.kinds:
            return replace(record, pressure_pa=nan)
        return record
