"""Simplified Geometric Localisation (paper eq. 5-7 with docs/errata.md items 3-5). O(1) per tick, no matrix solve.

For each anchor A with polygon neighbours B (next, counter-clockwise) and D (previous):
  AP = sqrt(d_A^2 - dH_A^2)                 projected distance, dH_A from A's own height (docs/errata.md item 4)
  cos(alpha) = (AP^2 + AB^2 - BP^2) / (2 AP AB)   law of cosines, minus sign (docs/errata.md item 3), clamped
  cos(beta)  = (AP^2 + AD^2 - DP^2) / (2 AP AD)
  alpha_bar  = (alpha + (angle_BAD - beta)) / 2    measured corner angle, not 90 deg (docs/errata.md item 5)
  P_A = A + AP (cos(phi), sin(phi)),  phi = heading(A->B) + alpha_bar
and eq. (7) averages the P_A. The angles are unsigned, so the construction only holds for a tag inside
the anchor polygon: outside it, or without a height, or with a range missing, the status says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import LOST_VARIANCE_M2, Estimate, Status
from hrc_localizer.frontend import TickInputs


@dataclass(frozen=True)
class SglCorner:
    """Precomputed geometry of one polygon corner: anchor and its two neighbours."""

    anchor: str
    nxt: str
    prev: str
    xy: tuple[float, float]
    z_m: float
    ab_m: float          # horizontal distance to the next anchor
    ad_m: float          # horizontal distance to the previous anchor
    heading_ab: float    # direction of A->B, rad
    corner_rad: float    # interior angle BAD, rad


def convex_hull_order(xy: np.ndarray) -> list[int]:
    """Indices of the convex hull vertices in counter-clockwise order (monotone chain)."""
    pts = sorted(range(len(xy)), key=lambda i: (xy[i, 0], xy[i, 1]))

    def cross(o, a, b):
        return (xy[a, 0] - xy[o, 0]) * (xy[b, 1] - xy[o, 1]) - (xy[a, 1] - xy[o, 1]) * (xy[b, 0] - xy[o, 0])

    lower, upper = [], []
    for i in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    for i in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


def build_corners(cell: Cell) -> tuple[SglCorner, ...]:
    pos = cell.positions_m()
    order = convex_hull_order(pos[:, :2])
    ids = cell.anchor_ids
    corners = []
    for k, i in enumerate(order):
        j, m = order[(k + 1) % len(order)], order[k - 1]
        a, b, d = pos[i, :2], pos[j, :2], pos[m, :2]
        ab, ad = b - a, d - a
        heading = math.atan2(ab[1], ab[0])
        corner = (math.atan2(ad[1], ad[0]) - heading) % (2 * math.pi)
        corners.append(SglCorner(ids[i], ids[j], ids[m], (float(a[0]), float(a[1])), float(pos[i, 2]),
                                 float(np.linalg.norm(ab)), float(np.linalg.norm(ad)), heading, corner))
    return tuple(corners)


def inside_polygon(xy: tuple[float, float], corners: tuple[SglCorner, ...]) -> bool:
    """Point in the convex polygon (corners counter-clockwise)."""
    x, y = xy
    for c in corners:
        ex, ey = math.cos(c.heading_ab), math.sin(c.heading_ab)
        if ex * (y - c.xy[1]) - ey * (x - c.xy[0]) < 0.0:
            return False
    return True


def _cos_angle(ap: float, side: float, other: float) -> tuple[float, bool]:
    """Law-of-cosines cosine at the anchor, clamped to [-1, 1]; second value says whether it was clamped."""
    c = (ap * ap + side * side - other * other) / (2.0 * ap * side)
    return (max(-1.0, min(1.0, c)), abs(c) > 1.0)


class SglEstimator:
    """SGL as a per-tick estimator. Covariance: the spread of the per-anchor points P_A (their sample
    covariance) plus the anchors' range variance in x and y; z variance from the height fusion."""

    method = "sgl"

    def __init__(self, cell: Cell) -> None:
        self.corners = build_corners(cell)

    def step(self, inputs: TickInputs) -> Estimate:
        h = inputs.height
        if h is None:
            return Estimate.lost(inputs.t_ns, self.method, "no height: SGL needs the barometric height")
        return self.solve(inputs.t_ns, {k: v.range_m for k, v in inputs.latest.items()},
                          {k: v.sd_m for k, v in inputs.latest.items()}, h.z_m, h.var_m2)

    def solve(self, t_ns: int, ranges_m: dict[str, float], sd_m: dict[str, float], z_m: float,
              z_var_m2: float) -> Estimate:
        proj: dict[str, float] = {}
        clamped = False
        for c in self.corners:
            d = ranges_m.get(c.anchor)
            if d is None:
                continue
            dh = z_m - c.z_m
            sq = d * d - dh * dh
            clamped |= sq < 0.0
            proj[c.anchor] = math.sqrt(max(sq, 0.0))
        xs, ys, missing = [], [], []
        for c in self.corners:
            ap, bp, dp = proj.get(c.anchor), proj.get(c.nxt), proj.get(c.prev)
            if ap is None or bp is None or dp is None:
                missing.append(c.anchor)
                continue
            if ap < 1e-6:  # the tag is (numerically) on the anchor's vertical: P_A = A
                xs.append(c.xy[0]); ys.append(c.xy[1])
                continue
            cos_a, ca = _cos_angle(ap, c.ab_m, bp)
            cos_b, cb = _cos_angle(ap, c.ad_m, dp)
            clamped |= ca or cb
            alpha_bar = 0.5 * (math.acos(cos_a) + (c.corner_rad - math.acos(cos_b)))
            phi = c.heading_ab + alpha_bar
            xs.append(c.xy[0] + ap * math.cos(phi))
            ys.append(c.xy[1] + ap * math.sin(phi))
        if not xs:
            return Estimate.lost(t_ns, self.method, f"missing ranges: {', '.join(sorted(missing))}")
        n = len(xs)
        x, y = sum(xs) / n, sum(ys) / n
        range_var = sum(s * s for s in sd_m.values()) / max(len(sd_m), 1)
        sxx = sum((v - x) ** 2 for v in xs) / n
        syy = sum((v - y) ** 2 for v in ys) / n
        sxy = sum((a - x) * (b - y) for a, b in zip(xs, ys)) / n
        cov = np.array([[sxx + range_var, sxy, 0.0], [sxy, syy + range_var, 0.0], [0.0, 0.0, z_var_m2]])
        p = np.array([x, y, z_m])
        if not inside_polygon((x, y), self.corners):
            cov[:2, :2] = np.eye(2) * LOST_VARIANCE_M2
            return Estimate(t_ns, p, cov, Status.LOST, self.method, "outside the anchor polygon")
        reasons = []
        if missing:
            reasons.append(f"missing ranges: {', '.join(sorted(missing))}")
        if clamped:
            reasons.append("inconsistent ranges clamped")
        return Estimate(t_ns, p, cov, Status.DEGRADED if reasons else Status.OK, self.method, "; ".join(reasons))
