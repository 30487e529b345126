"""Turns the asynchronous record stream into one `TickInputs` per localisation tick.

The front end owns what every estimator shares: range offset correction, rejection of physically
impossible ranges (negative, longer than the cell allows), the latest range per anchor with its age,
the height fusion, and the raw referenced barometer heights and IMU samples that arrived since the last tick.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorRecord, SensorStatus
from hrc_localizer.cell import Cell
from hrc_localizer.height import HeightEstimate, HeightFusion, HeightParams, RawHeight


@dataclass(frozen=True)
class RangeObs:
    """One offset-corrected range (m) to an anchor, with the anchor's LOS noise sd (m)."""

    t_ns: int
    anchor_id: str
    range_m: float
    sd_m: float


@dataclass(frozen=True, eq=False)
class TickInputs:
    t_ns: int
    new_ranges: tuple[RangeObs, ...]          # since the previous tick, in time order
    latest: Mapping[str, RangeObs]            # newest range per anchor no older than `max_range_age_s`
    height: HeightEstimate | None             # fused height at the tick (eq. 1-4)
    new_heights: tuple[RawHeight, ...]        # raw referenced barometer heights since the previous tick
    new_imu: tuple[ImuSample, ...]
    rejected_ranges: int = 0                  # impossible ranges dropped since the previous tick
    sensor_status: tuple[SensorStatus, ...] = ()


@dataclass(frozen=True)
class FrontendParams:
    max_range_age_s: float = 0.5     # a range older than this is not used by per-epoch methods
    max_range_margin_m: float = 5.0  # ranges beyond the cell's extent (max_plausible_range_m) + this are impossible
    height: HeightParams = field(default_factory=HeightParams)


def max_plausible_range_m(cell: Cell, margin_m: float = FrontendParams.max_range_margin_m) -> float:
    """The longest physically possible range in `cell` (m): the anchor-cloud diameter, or when the cell gives
    its `[room]` the farthest any anchor is from a corner of it if that is farther, plus `margin_m` (a tag
    can stand a little outside the anchors or the room, not farther). The room matters where the anchors
    span less than the room: a wall of anchors 1 m long (RCV seq5) sees a tag 6 m away."""
    pos = cell.positions_m()
    extent = float(np.max(np.linalg.norm(pos[:, None] - pos[None], axis=-1)))
    if cell.room is not None:
        corners = np.array(np.meshgrid(*zip(cell.room.min_m, cell.room.max_m), indexing="ij")).reshape(3, -1).T
        extent = max(extent, float(np.max(np.linalg.norm(pos[:, None] - corners[None], axis=-1))))
    return extent + margin_m


def plausible_range(raw_m, max_range_m: float):
    """True where a raw range (m, a float or an array) is physically possible: 0 < r < `max_range_m`.
    NaN and infinities compare false, so they are impossible too."""
    return (raw_m > 0.0) & (raw_m < max_range_m)


class Frontend:
    def __init__(self, cell: Cell, params: FrontendParams = FrontendParams(), use_base_baro: bool = True) -> None:
        self.cell = cell
        self.p = params
        self._anchor = {a.id: a for a in cell.anchors}
        self._max_range_m = max_plausible_range_m(cell, params.max_range_margin_m)
        self.height = HeightFusion(cell.barometer.base_height_m, cell.barometer.start_height_m,
                                   params.height, use_base=use_base_baro, tag_offset_m=cell.barometer.tag_offset_m)
        self._latest: dict[str, RangeObs] = {}
        self._new_ranges: list[RangeObs] = []
        self._new_heights: list[RawHeight] = []
        self._new_imu: list[ImuSample] = []
        self._status: list[SensorStatus] = []
        self._rejected = 0

    def feed(self, r: SensorRecord) -> None:
        if isinstance(r, RangeFrame):
            for anchor_id, raw in r.ranges_m.items():
                anchor = self._anchor.get(anchor_id)
                if anchor is None:
                    continue
                if not plausible_range(raw, self._max_range_m):
                    self._rejected += 1
                    continue
                obs = RangeObs(r.t_ns, anchor_id, raw - anchor.range_offset_m, anchor.range_sd_m)
                self._latest[anchor_id] = obs
                self._new_ranges.append(obs)
        elif isinstance(r, BaroSample):
            raw = self.height.on_baro(r)
            if raw is not None:
                self._new_heights.append(raw)
        elif isinstance(r, ImuSample):
            self.height.on_imu(r)
            self._new_imu.append(r)
        elif isinstance(r, SensorStatus):
            self._status.append(r)

    def tick(self, t_ns: int) -> TickInputs:
        max_age_ns = int(self.p.max_range_age_s * 1e9)
        latest = {k: v for k, v in self._latest.items() if t_ns - v.t_ns <= max_age_ns}
        out = TickInputs(t_ns=t_ns, new_ranges=tuple(self._new_ranges), latest=latest,
                         height=self.height.estimate(t_ns), new_heights=tuple(self._new_heights),
                         new_imu=tuple(self._new_imu), rejected_ranges=self._rejected,
                         sensor_status=tuple(self._status))
        self._new_ranges, self._new_heights, self._new_imu, self._status = [], [], [], []
        self._rejected = 0
        return out
