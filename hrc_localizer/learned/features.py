"""Per-tick model inputs, shared by training and streaming inference (torch-free).

Training windows and the live estimator must see byte-for-byte the same features, so both go through
`FeatureExtractor.step(TickInputs)`:

- **ranges**: the newest offset-corrected range of every model anchor (`TickInputs.latest`, which the
  front end keeps for `max_range_age_s` = 0.5 s). A range that did not arrive since the previous tick is
  *held* (its last value is reused, as a round-robin module requires). An anchor with no range within
  that age is *filled* with the distance from the SGL prior to the anchor (the range the prior predicts),
  so the network never sees a zero or a stale jump; the estimator reports filled ranges as degraded.
- **prior**: the SGL position (paper eq. 5-7) at the tick. SGL also returns a position when the tag is
  outside the anchor polygon (status lost, but x/y still informative), which is used; a NaN prior (no
  height or no ranges yet) holds the last finite one, or the room centre before any. The prior is clipped
  to the room box before normalisation (errata 6, docs/errata.md: a diverged prior must not reach the network raw).
- **normalisation** (`Normalization`): min-max to [0, 1] over the room box for positions (targets and
  prior), ranges divided by the longest anchor-to-room-corner distance. The constants live in the manifest.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimators.sgl import SglEstimator
from hrc_localizer.frontend import TickInputs

WINDOW_T = 10  # paper Sec. IV-A: time step T


@dataclass(frozen=True)
class Normalization:
    """Min-max constants: positions map `pos_min_m..pos_max_m` (the room box, m) to [0, 1]; ranges map
    `0..range_max_m` (m) to [0, 1]."""

    pos_min_m: tuple[float, float, float]
    pos_max_m: tuple[float, float, float]
    range_max_m: float

    @classmethod
    def for_room(cls, room_min_m, room_max_m, anchors_m: np.ndarray) -> "Normalization":
        """Constants for a room box and (N, 3) anchor positions: the range scale is the longest distance
        from an anchor to a room corner (every LOS range in the room is below it)."""
        lo, hi = np.asarray(room_min_m, float), np.asarray(room_max_m, float)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        rmax = float(np.max(np.linalg.norm(corners[None] - np.asarray(anchors_m, float)[:, None], axis=-1)))
        return cls(tuple(map(float, lo)), tuple(map(float, hi)), rmax)

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.pos_min_m, float)

    @property
    def span(self) -> np.ndarray:
        return np.asarray(self.pos_max_m, float) - self.lo

    def pos_to_unit(self, p_m: np.ndarray) -> np.ndarray:
        return (np.asarray(p_m, float) - self.lo) / self.span

    def unit_to_pos(self, u: np.ndarray) -> np.ndarray:
        return self.lo + np.asarray(u, float) * self.span

    def ranges_to_unit(self, d_m: np.ndarray) -> np.ndarray:
        return np.asarray(d_m, float) / self.range_max_m

    def clip_to_room(self, p_m: np.ndarray) -> np.ndarray:
        return np.clip(p_m, self.pos_min_m, self.pos_max_m)

    def to_dict(self) -> dict:
        return {"pos_min_m": list(self.pos_min_m), "pos_max_m": list(self.pos_max_m),
                "range_max_m": self.range_max_m}

    @classmethod
    def from_dict(cls, d: dict) -> "Normalization":
        return cls(tuple(map(float, d["pos_min_m"])), tuple(map(float, d["pos_max_m"])), float(d["range_max_m"]))


@dataclass(frozen=True, eq=False)
class TickFeatures:
    """Model inputs of one tick in metres (not normalised).

    ranges_m (N,): per model anchor, the used range; held (N,): True where no new range arrived since the
    previous tick; age_s (N,): age of the used range at the tick (inf when filled); filled (N,): True where
    no range exists within the front end's age limit (value from the prior); prior_m (3,): SGL position
    clipped to the room; prior_held: the prior is a held or default one (SGL gave no position).
    """

    t_ns: int
    ranges_m: np.ndarray
    held: np.ndarray
    age_s: np.ndarray
    filled: np.ndarray
    prior_m: np.ndarray
    prior_held: bool


class FeatureExtractor:
    """Turns `TickInputs` into `TickFeatures` for the anchors `anchor_ids` (model input order).
    Owns only its state: the SGL prior estimator and the last finite prior."""

    def __init__(self, cell: Cell, anchor_ids: tuple[str, ...], norm: Normalization) -> None:
        self.anchor_ids = tuple(anchor_ids)
        self.norm = norm
        self._anchor_pos = np.array([cell.anchor(a).position_m for a in self.anchor_ids], float)
        self._sgl = SglEstimator(cell)
        self._last_prior: np.ndarray | None = None
        self._last_t: dict[str, int] = {}

    def step(self, inputs: TickInputs) -> TickFeatures:
        est = self._sgl.step(inputs)
        prior_held = False
        if np.all(np.isfinite(est.p_m)):
            prior = self.norm.clip_to_room(np.array(est.p_m, float))
            self._last_prior = prior
        elif self._last_prior is not None:
            prior, prior_held = self._last_prior, True
        else:
            prior, prior_held = (self.norm.lo + 0.5 * self.norm.span), True
            if inputs.height is not None:  # the barometric height is the best z before any fix
                prior = prior.copy()
                prior[2] = float(np.clip(inputs.height.z_m, self.norm.pos_min_m[2], self.norm.pos_max_m[2]))
        n = len(self.anchor_ids)
        ranges = np.empty(n)
        held = np.zeros(n, bool)
        age = np.full(n, np.inf)
        filled = np.zeros(n, bool)
        for i, a in enumerate(self.anchor_ids):
            obs = inputs.latest.get(a)
            if obs is None:
                ranges[i] = float(np.linalg.norm(prior - self._anchor_pos[i]))
                held[i] = filled[i] = True
            else:
                ranges[i] = obs.range_m
                held[i] = self._last_t.get(a) == obs.t_ns
                age[i] = (inputs.t_ns - obs.t_ns) * 1e-9
                self._last_t[a] = obs.t_ns
        return TickFeatures(inputs.t_ns, ranges, held, age, filled, prior, prior_held)


def unit_row(f: TickFeatures, norm: Normalization) -> tuple[np.ndarray, np.ndarray]:
    """One tick's normalised (N,) ranges and (3,) prior, float32 (the ONNX input type)."""
    return norm.ranges_to_unit(f.ranges_m).astype(np.float32), norm.pos_to_unit(f.prior_m).astype(np.float32)


def unit_window(features: list[TickFeatures], norm: Normalization) -> tuple[np.ndarray, np.ndarray]:
    """Normalised (T, N) ranges and (T, 3) prior of a list of ticks, float32: the ticks' `unit_row`s stacked
    (the cast is elementwise, so casting each row first gives the same numbers)."""
    rows = [unit_row(f, norm) for f in features]
    return np.stack([r for r, _ in rows]), np.stack([p for _, p in rows])
