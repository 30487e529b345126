"""Random hand paths and obstacle layouts for training data that cover the cell, not a few scenes.

The drill tasks and arm trajectories repeat a handful of motions in fixed parts of the room, so a network
trained on them alone learns where each task happens (a circle through the middle of the cell put the
shipped Geo-LSTM 0.37 m off). `random_path` draws a seeded sequence of minimum-jerk reaches between via
points anywhere in the room at hand heights, with dwells; `random_boxes` a few extra tables and cabinets
(furniture or metal) that block lines of sight in other places than the world's own furniture. Both feed
`scenarios.replay`. Deterministic for a seed.
"""
from __future__ import annotations

import numpy as np

PATH_STEP_S = 0.02            # sample step of a path (s)
HAND_Z_M = (0.3, 2.0)         # via-point heights: a hand from knee to above the head
WALL_MARGIN_M = 0.3           # via points keep this far from the walls
SPEED_MPS = (0.3, 1.5)        # mean speed of one reach
DWELL_S = (0.0, 2.0)          # rest at a via point
MIN_REACH_S = 0.4             # a reach takes at least this long
BOXES = (1, 4)                # number of extra obstacles (inclusive range)
BOX_SIZE_M = ((0.4, 1.6), (0.4, 1.2), (0.5, 1.9))   # x, y, z extents of one obstacle
BOX_MATERIALS = ("furniture", "metal")


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def random_path(seed: int, room_lo, room_hi, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(t_s (N,), p_m (N, 3)): reaches between random via points in the room box, `duration_s` long."""
    rng = np.random.default_rng([seed, 0x9A7])
    lo = np.array([room_lo[0] + WALL_MARGIN_M, room_lo[1] + WALL_MARGIN_M, max(HAND_Z_M[0], room_lo[2] + 0.1)])
    hi = np.array([room_hi[0] - WALL_MARGIN_M, room_hi[1] - WALL_MARGIN_M, min(HAND_Z_M[1], room_hi[2] - 0.2)])
    t = np.arange(0.0, duration_s + 1e-9, PATH_STEP_S)
    p = np.empty((len(t), 3))
    here, t_now = rng.uniform(lo, hi), 0.0
    p[:] = here
    while t_now < duration_s:
        target = rng.uniform(lo, hi)
        move = max(float(np.linalg.norm(target - here)) / rng.uniform(*SPEED_MPS), MIN_REACH_S)
        m = (t >= t_now) & (t < t_now + move)
        p[m] = here + (target - here) * _min_jerk((t[m] - t_now) / move)[:, None]
        t_now += move
        dwell = rng.uniform(*DWELL_S)
        p[t >= t_now] = target
        t_now += dwell
        here = target
    return t, p


def random_boxes(seed: int, room_lo, room_hi) -> list[dict]:
    """Obstacles (world.toml entries in the cell frame) standing on the floor at random places."""
    rng = np.random.default_rng([seed, 0xB0C])
    out = []
    for k in range(int(rng.integers(BOXES[0], BOXES[1] + 1))):
        size = np.array([rng.uniform(*r) for r in BOX_SIZE_M])
        lo_xy = rng.uniform(np.asarray(room_lo[:2]), np.asarray(room_hi[:2]) - size[:2])
        lo = [float(lo_xy[0]), float(lo_xy[1]), float(room_lo[2])]
        hi = [lo[0] + float(size[0]), lo[1] + float(size[1]), float(room_lo[2] + size[2])]
        out.append({"name": f"random-{k}", "material": str(rng.choice(BOX_MATERIALS)), "min_m": lo, "max_m": hi})
    return out
