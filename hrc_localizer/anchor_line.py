"""Anchors on one line in the horizontal plane (mounted along a wall).

Ranges from such anchors, with a height, fix the tag's position along the line and its distance from the
vertical plane through the line, but not on which side of that plane it is: the tag and its mirror image
in the plane see the same ranges. A room box on one side of the line (the wall's inside) says which image
is real. `RoomSide` folds positions, velocities and covariances into that side; every estimator that runs
on such a cell applies it (docs/localizer.md, "Anchors on one line").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The horizontal spread of the anchors across their best line below this fraction of the spread along it:
# the anchors are (nearly) collinear in the horizontal plane.
COLLINEAR_FRACTION = 0.05
# How far the room box may reach behind the anchors' line (m): anchors mounted a little in front of a wall,
# or a line slightly askew to the box. A tag nearer the plane than this can be folded to the wrong side;
# its error is then at most twice its distance from the plane.
ROOM_BEHIND_TOLERANCE_M = 0.3
# A least-squares start this close to the plane (m) is moved this far into the room: in the plane the
# ranges' derivative across it is zero and Gauss-Newton cannot leave it.
START_OFFSET_M = 0.5


def horizontally_collinear(positions_m: np.ndarray) -> bool:
    """True when the anchors (N, 3) lie (nearly) on one line, in 3D or seen from above."""
    centred = positions_m - positions_m.mean(axis=0)
    for coords in (centred, centred[:, :2]):
        s = np.linalg.svd(coords, compute_uv=False)
        if s[1] < COLLINEAR_FRACTION * max(s[0], 1e-9):
            return True
    return False


@dataclass(frozen=True)
class RoomSide:
    """The vertical plane through the anchors' line: a point of it and its horizontal unit normal pointing
    into the room (world x, y)."""

    origin_xy_m: tuple[float, float]
    normal_xy: tuple[float, float]

    def offset_m(self, p_m: np.ndarray) -> float:
        """Signed horizontal distance (m) of position `p_m` from the plane, positive inside the room."""
        return float((p_m[0] - self.origin_xy_m[0]) * self.normal_xy[0] + (p_m[1] - self.origin_xy_m[1]) * self.normal_xy[1])

    def _normal(self) -> np.ndarray:
        return np.array([self.normal_xy[0], self.normal_xy[1], 0.0])

    def reflection(self) -> np.ndarray:
        """The 3 x 3 reflection in the plane (it acts on positions relative to the plane, on velocities and
        on covariances as R C R)."""
        n = self._normal()
        return np.eye(3) - 2.0 * np.outer(n, n)

    def mirrored(self, p_m: np.ndarray) -> np.ndarray:
        """The mirror image of position `p_m` in the plane."""
        return np.asarray(p_m, float) - 2.0 * self.offset_m(p_m) * self._normal()

    def folded(self, p_m: np.ndarray, cov_m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position, covariance) of a fix moved to its mirror image when it lies behind the plane (the
        ranges cannot tell the two apart; the room can)."""
        if self.offset_m(p_m) >= 0.0:
            return p_m, cov_m2
        r = self.reflection()
        return self.mirrored(p_m), r @ cov_m2 @ r

    def start(self, p_m: np.ndarray) -> np.ndarray:
        """A Gauss-Newton start on the room side: `p_m` folded in and at least START_OFFSET_M from the plane."""
        p = np.asarray(p_m, float).copy()
        d = self.offset_m(p)
        if d < START_OFFSET_M:
            p[:2] += (max(abs(d), START_OFFSET_M) - d) * np.asarray(self.normal_xy)
        return p


def room_side(positions_m: np.ndarray, room_min_m, room_max_m) -> tuple[RoomSide | None, str]:
    """(the room side of collinear anchors, "") or (None, why the box cannot tell the side)."""
    origin = positions_m[:, :2].mean(axis=0)
    direction = np.linalg.svd(positions_m[:, :2] - origin)[2][0]
    normal = np.array([-direction[1], direction[0]])
    lo, hi = np.asarray(room_min_m, float), np.asarray(room_max_m, float)
    corners = np.array([[x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
    offsets = (corners - origin) @ normal
    if -offsets.min() > offsets.max():
        normal, offsets = -normal, -offsets
    behind = float(-offsets.min())
    if behind > ROOM_BEHIND_TOLERANCE_M:
        return None, (f"the [room] box reaches {behind:.2f} m behind the anchors' line (at most "
                      f"{ROOM_BEHIND_TOLERANCE_M} m): it does not say on which side of the line the tag is")
    return RoomSide((float(origin[0]), float(origin[1])), (float(normal[0]), float(normal[1]))), ""
