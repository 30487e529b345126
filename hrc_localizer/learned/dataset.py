"""Training data: record streams -> per-tick features + truth -> windows of T ticks (torch-free).

A run (one scenario and seed, or one recorded log) goes through the same `Frontend` / `ticks` pipeline at
20 Hz as `locate`, then through `FeatureExtractor` (see features.py for the missing-range handling). The
target of a window is the truth interpolated at its last tick (the estimate a streaming model gives at
that tick). Windows never cross runs, and the split into train / validation / test is by run (scenario and
seed), never by random windows: windows of one trajectory overlap and would leak across a random split.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from firmware_io.records import SensorRecord, TruthSample
from hrc_localizer.cell import Cell
from hrc_localizer.evaluate import interpolate_truth
from hrc_localizer.frontend import Frontend
from hrc_localizer.learned.features import WINDOW_T, FeatureExtractor, Normalization
from hrc_localizer.pipeline import ticks

RATE_HZ = 20.0  # the paper's output rate and the localiser's tick rate

# Default split by seed (docs/architecture.md: seeded randomness; issue 3: split by trajectory and seed). Test seeds >= 100
# are reserved for the benchmark and are never simulated by training.
TRAIN_SEEDS = (1, 2, 3, 4, 5, 6)
VAL_SEEDS = (7, 8)
TEST_SEED_MIN = 100
DRILL_SCENARIOS = ("task1", "task2", "task3")
ARM_SCENARIOS = ("arm1", "arm2", "arm3")


@dataclass(frozen=True, eq=False)
class RunFeatures:
    """One run as arrays over its M ticks: t_ns (M,), ranges_m (M, N), held / filled (M, N) bool,
    prior_m (M, 3), truth_m (M, 3) and truth_ok (M,) (truth known at the tick)."""

    name: str
    t_ns: np.ndarray
    ranges_m: np.ndarray
    held: np.ndarray
    filled: np.ndarray
    prior_m: np.ndarray
    truth_m: np.ndarray
    truth_ok: np.ndarray

    def part(self, keep: np.ndarray, name: str) -> "RunFeatures":
        """The ticks where `keep` (M,) is True, as a run of its own (for a split by time)."""
        return RunFeatures(name, self.t_ns[keep], self.ranges_m[keep], self.held[keep], self.filled[keep],
                           self.prior_m[keep], self.truth_m[keep], self.truth_ok[keep])


def run_features(name: str, records: Sequence[SensorRecord], cell: Cell, anchor_ids: tuple[str, ...],
                 norm: Normalization, rate_hz: float = RATE_HZ) -> RunFeatures:
    """Features of every tick of one time-ordered record stream (TruthSample records give the truth)."""
    truth = [r for r in records if isinstance(r, TruthSample)]
    fx = FeatureExtractor(cell, anchor_ids, norm)
    feats = [fx.step(inputs) for inputs in ticks(records, Frontend(cell), rate_hz)]
    t = np.array([f.t_ns for f in feats], dtype=np.int64)
    tt = np.array([r.t_ns for r in truth], dtype=np.int64)
    tp = np.array([r.p_m for r in truth], dtype=float).reshape(-1, 3)
    truth_m, ok = interpolate_truth(t, tt, tp)
    return RunFeatures(name, t, np.array([f.ranges_m for f in feats]).reshape(len(feats), len(anchor_ids)),
                       np.array([f.held for f in feats]).reshape(len(feats), -1),
                       np.array([f.filled for f in feats]).reshape(len(feats), -1),
                       np.array([f.prior_m for f in feats]).reshape(-1, 3), truth_m, ok)


def split_by_time(run: RunFeatures, fraction: float, T: int = WINDOW_T) -> tuple[RunFeatures, RunFeatures]:
    """(earlier part, last `fraction` of the ticks with truth) of one run: validation by time. The earlier
    part stops T ticks before the later one starts, so no window of one part contains a tick of the other."""
    idx = np.flatnonzero(run.truth_ok)
    if len(idx) < 4 * T:
        raise ValueError(f"{run.name}: too short to split by time ({len(idx)} ticks with truth)")
    start = int(idx[int(len(idx) * (1.0 - fraction))])
    ticks = np.arange(len(run.t_ns))
    return (run.part(ticks < start - T, f"{run.name} (before the split)"),
            run.part(ticks >= start, f"{run.name} (after the split)"))


@dataclass(frozen=True, eq=False)
class Windows:
    """Normalised windows: ranges (W, T, N), prior (W, T, 3), target (W, 3) in [0, 1], float32, the run
    index of each window (for per-run metrics) and its training weight (W,) (None: all 1)."""

    ranges: np.ndarray
    prior: np.ndarray
    target: np.ndarray
    run: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    weight: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.target)

    def weights(self) -> np.ndarray:
        return np.ones(len(self), np.float32) if self.weight is None else self.weight.astype(np.float32)


def make_windows(runs: Iterable[RunFeatures], norm: Normalization, T: int = WINDOW_T, stride: int = 1,
                 run_weights: Sequence[float] | None = None) -> Windows:
    """Every `stride`-th window of T consecutive ticks whose last tick has truth; never across runs.
    `run_weights` gives every window of run k the training weight run_weights[k]."""
    rs, ps, ys, ks = [], [], [], []
    runs = list(runs)
    for k, run in enumerate(runs):
        r = norm.ranges_to_unit(run.ranges_m)
        p = norm.pos_to_unit(run.prior_m)
        y = norm.pos_to_unit(run.truth_m)
        ends = np.arange(T - 1, len(run.t_ns), stride)
        ends = ends[run.truth_ok[ends]]
        if len(ends) == 0:
            continue
        idx = ends[:, None] - np.arange(T - 1, -1, -1)[None, :]
        rs.append(r[idx]); ps.append(p[idx]); ys.append(y[ends]); ks.append(np.full(len(ends), k))
    if not ys:
        raise ValueError("no window with truth: the runs are shorter than T ticks or carry no truth")
    run_idx = np.concatenate(ks)
    weight = None if run_weights is None else np.asarray(run_weights, np.float32)[run_idx]
    return Windows(np.concatenate(rs).astype(np.float32), np.concatenate(ps).astype(np.float32),
                   np.concatenate(ys).astype(np.float32), run_idx, weight)
