"""World geometry: the room box, the furniture boxes and how a scenario written for the paper's lab is
placed into another cell.

Furniture and via points are written in the frame of the paper's cell (scenarios/data/paper-lab.toml,
origin at the room centre on the floor). For another cell the layout is moved to the centre of that
cell's room and, only when it would not fit, shrunk uniformly in x and y (`Placement`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from scenarios.spec import CellSpec

# The frame every layout is written in: the paper's room (Sec. IV-A: 7 x 5 x 2.6 m), origin at its centre on
# the floor (the [room] of scenarios/data/paper-lab.toml).
PAPER_ROOM_MIN_M = (-3.5, -2.5, 0.0)
PAPER_ROOM_MAX_M = (3.5, 2.5, 2.6)

# Codes of the obstacle kinds in the per-range labels (0 = line of sight). The order is the severity:
# when several obstacles block one range the worst one decides the NLOS bias model.
LOS, BODY, ROBOT, FURNITURE, METAL = 0, 1, 2, 3, 4
KIND_NAMES = {LOS: "los", BODY: "body", ROBOT: "robot", FURNITURE: "furniture", METAL: "metal"}
MATERIAL_CODES = {"body": BODY, "robot": ROBOT, "furniture": FURNITURE, "wood": FURNITURE, "metal": METAL}


@dataclass(frozen=True, eq=False)
class Boxes:
    """Axis-aligned boxes: `lo`, `hi` (M, 3) corners (world, m), `kind` (M,) obstacle codes, `names`."""

    lo: np.ndarray
    hi: np.ndarray
    kind: np.ndarray
    names: tuple[str, ...]

    @classmethod
    def empty(cls) -> "Boxes":
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, int), ())

    def __len__(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class Placement:
    """Maps a paper-frame point p to the cell: centre + scale * (p - paper_centre) in x, y; z unchanged."""

    paper_centre_xy: tuple[float, float]
    centre_xy: tuple[float, float]
    scale: float

    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.array(p, float)
        p[..., :2] = np.asarray(self.centre_xy) + self.scale * (p[..., :2] - np.asarray(self.paper_centre_xy))
        return p


def placement_for(cell: CellSpec, extent_min_xy: Sequence[float], extent_max_xy: Sequence[float],
                  margin_m: float = 0.3) -> Placement:
    """Placement of a layout whose paper-frame xy extent is [extent_min_xy, extent_max_xy] into `cell`'s
    room: identity for the paper's room; otherwise centred and, if needed, shrunk to keep `margin_m`
    from the walls."""
    lo, hi = cell.room_box()
    paper_lo, paper_hi = np.array(PAPER_ROOM_MIN_M), np.array(PAPER_ROOM_MAX_M)
    paper_c = (paper_lo[:2] + paper_hi[:2]) / 2
    c = (lo[:2] + hi[:2]) / 2
    if np.allclose(lo, paper_lo) and np.allclose(hi, paper_hi):
        return Placement(tuple(paper_c), tuple(c), 1.0)
    half_needed = np.maximum(np.abs(np.asarray(extent_min_xy) - paper_c), np.abs(np.asarray(extent_max_xy) - paper_c))
    half_avail = np.maximum((hi[:2] - lo[:2]) / 2 - margin_m, 0.05)
    scale = float(min(1.0, np.min(half_avail / np.maximum(half_needed, 1e-6))))
    return Placement(tuple(paper_c), tuple(c), scale)


def furniture_boxes(entries: Sequence[Mapping[str, Any]], placement: Placement, room_min: np.ndarray,
                    room_max: np.ndarray) -> Boxes:
    """Boxes from data entries (`name`, `material`, `min_m`, `max_m` in the paper frame), placed into the
    cell and clipped to its room; boxes that end up empty are dropped."""
    lo, hi, kind, names = [], [], [], []
    for e in entries:
        a = placement(np.asarray(e["min_m"], float))
        b = placement(np.asarray(e["max_m"], float))
        a, b = np.maximum(np.minimum(a, b), room_min), np.minimum(np.maximum(a, b), room_max)
        if np.all(b > a):
            lo.append(a); hi.append(b); names.append(str(e["name"]))
            kind.append(MATERIAL_CODES[str(e.get("material", "furniture"))])
    if not names:
        return Boxes.empty()
    return Boxes(np.array(lo), np.array(hi), np.array(kind, int), tuple(names))


def robot_table_box(cell: CellSpec, table: Mapping[str, Any]) -> dict[str, Any]:
    """The robot's table as a box entry in the *cell* frame: footprint `half_size_xy_m` around the robot
    base, from the floor up to the base height (the Panda stands on it)."""
    x, y, z = cell.robot_base_position_m
    hx, hy = table["half_size_xy_m"]
    return {"name": "robot_table", "material": table.get("material", "metal"),
            "min_m": [x - hx, y - hy, 0.0], "max_m": [x + hx, y + hy, max(z, 0.01)]}


def concat(*boxes: Boxes) -> Boxes:
    boxes = [b for b in boxes if len(b)]
    if not boxes:
        return Boxes.empty()
    return Boxes(np.concatenate([b.lo for b in boxes]), np.concatenate([b.hi for b in boxes]),
                 np.concatenate([b.kind for b in boxes]), tuple(n for b in boxes for n in b.names))
