"""A small seeded stand-in for the simulator: a tag wandering in the paper's 4-anchor cell.

Ranges at 20 Hz with LOS noise (0.08 m sd), an occasional positive NLOS bias, rare dropouts; tag and
base barometers at 20 Hz (1 Pa noise, a common drift); truth at 20 Hz. Enough to exercise the learned
pipeline in tests without the full simulator.
"""
from __future__ import annotations

import numpy as np

from firmware_io.records import BaroSample, RangeFrame, TruthSample
from hrc_localizer.cell import parse_cell
from hrc_localizer.height import height_to_pressure_pa
from tests.hrc_localizer.synth import PAPER_CELL_TOML  # one copy of the paper cell text for the tests

ROOM_MIN_M = (-3.5, -2.5, 0.0)
ROOM_MAX_M = (3.5, 2.5, 2.6)


def paper_cell():
    return parse_cell(PAPER_CELL_TOML, source="<synthetic paper cell>")


def trajectory(seed: int, duration_s: float, rate_hz: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """(t_s (M,), p_m (M, 3)): a sum of slow sinusoids inside the anchor square, z in 0.4-1.6 m."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    p = np.zeros((len(t), 3))
    centre, amp = np.array([0.0, 0.0, 1.0]), np.array([1.8, 1.8, 0.55])
    for k in range(3):
        f = rng.uniform(0.02, 0.12, 3)
        ph = rng.uniform(0, 2 * np.pi, 3)
        w = rng.dirichlet(np.ones(3))
        p[:, k] = centre[k] + amp[k] * np.sum(w[None] * np.sin(2 * np.pi * f[None] * t[:, None] + ph[None]), axis=1)
    return t, p


def records(seed: int, duration_s: float = 30.0, dropout: float = 0.01, nlos: float = 0.05):
    """Time-ordered RangeFrame / BaroSample / TruthSample records of one synthetic run."""
    cell = paper_cell()
    rng = np.random.default_rng(10_000 + seed)
    t, p = trajectory(seed, duration_s)
    anchors = cell.positions_m()
    drift = np.cumsum(rng.normal(0, 0.05, len(t)))  # Pa, common to both barometers
    out = []
    for i, ti in enumerate(t):
        t_ns = int(round(ti * 1e9))
        d = np.linalg.norm(anchors - p[i], axis=1) + rng.normal(0, 0.08, len(anchors))
        d += np.where(rng.random(len(anchors)) < nlos, rng.exponential(0.4, len(anchors)), 0.0)
        ranges = {a: float(v) for a, v, keep in zip(cell.anchor_ids, d, rng.random(len(anchors)) >= dropout) if keep}
        out.append(TruthSample(t_ns, tuple(map(float, p[i]))))
        if ranges:
            out.append(RangeFrame(t_ns, ranges))
        out.append(BaroSample(t_ns, "tag", height_to_pressure_pa(p[i, 2]) + drift[i] + rng.normal(0, 1.0)))
        out.append(BaroSample(t_ns, "base", height_to_pressure_pa(1.914) + drift[i] + rng.normal(0, 1.0)))
    return out
