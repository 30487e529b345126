"""Position outside the cell volume: an estimate where no hand can be is wrong, whatever its covariance says.

The volume is a box when one is given (the cell's `[room]`); without one, the anchors' horizontal convex hull
grown by a margin, between heights derived from the anchors (`VolumeParams`). An estimate counts as outside when
its distance to the volume exceeds `gate_sigma` times its largest standard deviation: status `lost`.
"""
from __future__ import annotations

import math

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.sgl import convex_hull_order
from hrc_localizer.frontend import TickInputs
from hrc_localizer.integrity.params import VolumeParams
from hrc_localizer.integrity.report import CheckResult

Box = tuple[tuple[float, float, float], tuple[float, float, float]]


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = min(max(float((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0), 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


class CellVolume:
    """Where the hand can be: `distance_outside_m(p)` is 0 inside and the distance to the volume outside."""

    def __init__(self, cell: Cell, params: VolumeParams = VolumeParams(), box_m: Box | None = None) -> None:
        self.box_m = None if box_m is None else (np.asarray(box_m[0], float), np.asarray(box_m[1], float))
        if self.box_m is not None and not np.all(self.box_m[0] < self.box_m[1]):
            raise ValueError(f"volume box is empty: min {box_m[0]} max {box_m[1]}")
        pos = cell.positions_m()
        self.margin_m = params.hull_margin_m
        self.hull_xy = pos[convex_hull_order(pos[:, :2]), :2]
        self.z_range_m = ((float(self.box_m[0][2]), float(self.box_m[1][2])) if self.box_m is not None else
                          (float(pos[:, 2].min()) - params.vertical_margin_m,
                           float(pos[:, 2].max()) + params.vertical_margin_m))

    def describe(self) -> str:
        if self.box_m is not None:
            return "the cell's room"
        return f"the anchors' hull + {self.margin_m:g} m"

    def _outside_hull_m(self, xy: np.ndarray) -> float:
        hull = self.hull_xy
        edges = np.roll(hull, -1, axis=0) - hull
        rel = xy - hull
        inside = bool(np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0.0))  # counter-clockwise hull
        if inside:
            return 0.0
        return min(_segment_distance(xy, a, b) for a, b in zip(hull, np.roll(hull, -1, axis=0)))

    def distance_outside_m(self, p_m: np.ndarray) -> float:
        p = np.asarray(p_m, float)
        if self.box_m is not None:
            lo, hi = self.box_m
            return float(np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0)))
        horizontal = max(self._outside_hull_m(p[:2]) - self.margin_m, 0.0)
        z_lo, z_hi = self.z_range_m
        vertical = max(z_lo - p[2], p[2] - z_hi, 0.0)
        return math.hypot(horizontal, vertical)


class VolumeCheck:
    name = "volume"

    def __init__(self, volume: CellVolume, params: VolumeParams = VolumeParams()) -> None:
        self.volume = volume
        self.p = params

    def observe(self, record) -> None:
        pass

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = estimate.p_m
        if estimate.status is Status.LOST or not np.isfinite(p).all() or not np.isfinite(estimate.cov_m2).all():
            return CheckResult.idle(self.name, math.nan, "m")
        sd_max = math.sqrt(max(float(np.linalg.eigvalsh(estimate.cov_m2)[-1]), 0.0))
        allowance = self.p.gate_sigma * sd_max
        outside = self.volume.distance_outside_m(p)
        if outside <= allowance:
            return CheckResult.passed(self.name, outside, allowance, "m")
        where = ", ".join(f"{v:.2f}" for v in p)
        return CheckResult(self.name, Status.LOST, outside, allowance, "m",
                           f"position ({where}) m is {outside:.2f} m outside {self.volume.describe()}")
