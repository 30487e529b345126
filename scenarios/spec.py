"""The cell as the simulator sees it: anchors, barometer, robot base pose and the room box.

`CellSpec` is a plain frozen record so this package never imports `hrc_localizer` (the simulator sits below
the estimation core): the simulator never reads a cell file. `hrc_localizer.cell` parses cell files, and
`hrc_localizer.scenario_bridge.to_cell_spec` turns its `Cell` into a `CellSpec`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from robot_bridge.panda_model import DEFAULT_BASE_POSITION_M, DEFAULT_BASE_RPY_DEG

Vec3 = tuple[float, float, float]

# Room derived from a cell's anchors when the cell file gives no [room]: their horizontal extent plus this
# margin (the paper's anchors sit 0.015-1.0 m inside the walls), floor at z = 0 and the ceiling at least this
# far above the highest anchor.
DERIVED_ROOM_MARGIN_M = 0.5
DERIVED_CEILING_ABOVE_ANCHORS_M = 0.5
DEFAULT_ROOM_HEIGHT_M = 2.6


def default_cell_path() -> Path:
    """Path of the packaged paper cell file (`scenarios/data/paper-lab.toml`)."""
    return Path(__file__).resolve().parent / "data" / "paper-lab.toml"


@dataclass(frozen=True)
class CellSpec:
    """Geometry of one cell, world frame, metres.

    anchors: anchor id -> (x, y, z), in reporting order.
    base_height_m: world z of the fixed base barometer; None when the cell has none (no base samples).
    robot_base_position_m / robot_base_rpy_deg: Panda base (panda_link0) pose.
    room_min_m / room_max_m: the room box (the cell file's [room]); None derives it from the anchors.
    tag_baro_offset_m: how much higher the tag barometer reads than it is, relative to the base one (the
    cell file's `barometer.tag_offset_m`): simulated, so that a calibrated cell's devices are what it says.
    """

    anchors: Mapping[str, Vec3]
    base_height_m: float | None = 1.914
    robot_base_position_m: Vec3 = DEFAULT_BASE_POSITION_M
    robot_base_rpy_deg: Vec3 = DEFAULT_BASE_RPY_DEG
    room_min_m: Vec3 | None = None
    room_max_m: Vec3 | None = None
    name: str = "cell"
    tag_baro_offset_m: float = 0.0

    def __post_init__(self) -> None:
        anchors = {str(k): tuple(float(c) for c in v) for k, v in dict(self.anchors).items()}
        if len(anchors) < 3:
            raise ValueError(f"a cell needs at least 3 anchors, got {len(anchors)}")
        for k, v in anchors.items():
            if len(v) != 3 or not all(math.isfinite(c) for c in v):
                raise ValueError(f"anchor {k!r}: position must be three finite numbers, got {v!r}")
        object.__setattr__(self, "anchors", MappingProxyType(anchors))
        if (self.room_min_m is None) != (self.room_max_m is None):
            raise ValueError("give both room_min_m and room_max_m or neither")
        if self.room_min_m is not None and not all(a < b for a, b in zip(self.room_min_m, self.room_max_m)):
            raise ValueError(f"room box is empty: min {self.room_min_m} max {self.room_max_m}")

    @property
    def anchor_ids(self) -> tuple[str, ...]:
        return tuple(self.anchors)

    def anchor_array(self) -> np.ndarray:
        """(K, 3) anchor positions in `anchor_ids` order, metres."""
        return np.array([self.anchors[a] for a in self.anchor_ids], dtype=float)

    def room_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) corners of the room, metres. The explicit box if given; otherwise the anchors'
        horizontal extent plus a margin, floor at 0, ceiling at least `DERIVED_CEILING_ABOVE_ANCHORS_M` above
        the highest anchor (and not lower than 2.6 m)."""
        if self.room_min_m is not None:
            return np.array(self.room_min_m, float), np.array(self.room_max_m, float)
        p = self.anchor_array()
        lo = p.min(axis=0) - DERIVED_ROOM_MARGIN_M
        hi = p.max(axis=0) + DERIVED_ROOM_MARGIN_M
        lo[2] = min(0.0, float(p[:, 2].min()))
        hi[2] = max(DEFAULT_ROOM_HEIGHT_M, float(p[:, 2].max()) + DERIVED_CEILING_ABOVE_ANCHORS_M)
        return lo, hi
