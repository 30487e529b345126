"""Miswired anchor map: are the ranges better explained with two anchors' ids swapped?

At every tick the newest ranges (at most `max_range_age_s` old) get a least-squares fix (at the fused height
when there is one) under the cell's map; its robust (Huber) cost is summed over a sliding window. While that
sum is beyond its chi-square bound, and through the first `startup_s` of fixes, the ranges are also fitted
under the pairwise swaps of two anchors (each swapped range corrected with the offset of the anchor it is then
assumed to come from), at most `max_swaps_per_tick` of them per tick in turn, all in one vectorised
Gauss-Newton. A swap judged on at least `min_swap_epochs` ticks that explains the ranges `min_improvement`
times better than the cell's map makes it miswired (`lost`, naming the swap and every swap within
`ambiguity_ratio` of it: in a symmetric layout two swaps can be mirror images of each other). A consistent
cell pays one fix per tick. This runs from the first ranges (start-up) and at any time after.

What no range test can see: a swap that maps the anchor layout onto itself. In the paper's square cell,
swapping the diagonal anchors A and C (or B and D) reflects the whole problem about the other diagonal: the
swapped ranges fit the mirrored hand position, and the two anchors' different range offsets are absorbed by
moving the fix along the diagonal (docs/integrity.md: what was tried).
"""
from __future__ import annotations

import functools
import itertools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.wls import RIDGE_XY, RIDGE_XYZ, start_point
from hrc_localizer.frontend import TickInputs
from hrc_localizer.integrity.params import AnchorMapParams, InnovationParams
from hrc_localizer.integrity.report import CheckResult

Swap = tuple[str, str]


@functools.lru_cache(maxsize=4096)
def chi2_bound(dof: int, alpha: float) -> float:
    from scipy import special
    return 2.0 * float(special.gammainccinv(dof / 2.0, alpha))  # the chi-square (1 - alpha) quantile


GN_ITERATIONS = 10     # Gauss-Newton steps at most (warm-started fixes converge in 2-3)
GN_TOLERANCE_M = 1e-4  # ... stopping once every step is below this


def batched_fit(anchors_m: np.ndarray, ranges_m: np.ndarray, sd_m: np.ndarray, p0_m: np.ndarray,
                z_fixed_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares fix of `wls.gauss_newton` (same cost, same steps) for H hypotheses at once:
    anchors (H, n, 3), ranges (H, n), sd (n,), starts (H, 3); returns the fixes (H, 3) and the residuals
    (H, n), measured - fitted."""
    p = np.array(p0_m, dtype=float)
    if z_fixed_m is not None:
        p[:, 2] = z_fixed_m
    free = slice(0, 2) if z_fixed_m is not None else slice(0, 3)
    w = 1.0 / np.square(sd_m)
    eye = RIDGE_XY if z_fixed_m is not None else RIDGE_XYZ
    for _ in range(GN_ITERATIONS):
        diff = p[:, None, :] - anchors_m
        dist = np.maximum(np.sqrt(np.einsum("hij,hij->hi", diff, diff)), 1e-6)
        jac = (diff / dist[..., None])[..., free]
        info = np.einsum("hij,hik->hjk", jac * w[None, :, None], jac) + eye
        grad = np.einsum("hij,hi->hj", jac, w * (ranges_m - dist))
        try:
            step = np.linalg.solve(info, grad[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        p[:, free] += step
        if np.abs(step).max(initial=0.0) < GN_TOLERANCE_M:
            break
    diff = p[:, None, :] - anchors_m
    return p, ranges_m - np.sqrt(np.einsum("hij,hij->hi", diff, diff))


def huber(e: np.ndarray, k: float) -> np.ndarray:
    """Huber's cost, e^2 inside +-k and linear outside (so one NLOS range weighs at most linearly)."""
    a = np.abs(e)
    return np.where(a <= k, e * e, 2.0 * k * a - k * k)


@dataclass(frozen=True, eq=False)
class _Epoch:
    t_ns: int
    dof: int
    cost: float                   # under the cell's map
    swap_costs: np.ndarray | None  # per swap (NaN: not fitted at this tick), when the map was in doubt


class AnchorMapCheck:
    name = "anchor_map"

    def __init__(self, cell: Cell, params: AnchorMapParams = AnchorMapParams(),
                 unmodelled_sd_m: float = InnovationParams().unmodelled_sd_m) -> None:
        self.p = params
        self.u2 = unmodelled_sd_m ** 2
        self.anchor_m = {a.id: np.array(a.position_m, float) for a in cell.anchors}
        self.offset_m = {a.id: a.range_offset_m for a in cell.anchors}
        self.swaps: tuple[Swap, ...] = tuple(itertools.combinations(cell.anchor_ids, 2))
        self._window: deque[_Epoch] = deque()
        self._held: tuple[int, CheckResult] | None = None
        self._last_fix: dict[Swap | None, np.ndarray] = {}  # warm starts: each hypothesis' previous fix
        self._first_ns: int | None = None                   # the first tick with a fix (start-up)
        self._next_swap = 0                                 # the swaps are fitted in turn, a slice per tick
        # the cell's map (the hypothesis of every tick) per tuple of range labels: (anchors (1, n, 3) m,
        # range offsets (1, n) m), read-only
        self._own_map: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def observe(self, record) -> None:
        pass

    def _costs(self, hypotheses: list[Swap | None], labels: list[str], raw: np.ndarray, sd: np.ndarray,
               z: float | None) -> np.ndarray:
        """Robust cost of a fix of the raw ranges measured under `labels`, per hypothesis: the cell's map (None)
        or the two anchors of a swap exchanged."""
        if hypotheses == [None]:
            anchors, offsets = self._cell_map(tuple(labels))
        else:
            sources = [labels if h is None else [h[1] if x == h[0] else h[0] if x == h[1] else x for x in labels] for h in hypotheses]
            anchors = np.array([[self.anchor_m[a] for a in src] for src in sources])
            offsets = np.array([[self.offset_m[a] for a in src] for src in sources])
        ranges = raw[None, :] - offsets
        starts = np.array([self._last_fix[h] if h in self._last_fix else start_point(a, r, z)
                           for h, a, r in zip(hypotheses, anchors, ranges)])
        fixes, residuals = batched_fit(anchors, ranges, sd, starts, z)
        costs = np.sum(huber(residuals / sd, self.p.huber_k), axis=1)
        for h, fix, cost in zip(hypotheses, fixes, costs):
            if np.isfinite(cost) and np.isfinite(fix).all():
                self._last_fix[h] = fix
            else:
                self._last_fix.pop(h, None)
        return np.where(np.isfinite(costs), costs, math.inf)

    def _cell_map(self, labels: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """`_costs`' anchors and offsets of the cell's map alone for ranges measured under `labels` (built once
        per tuple of labels: it is every tick's hypothesis)."""
        arrays = self._own_map.get(labels)
        if arrays is None:
            arrays = (np.array([[self.anchor_m[a] for a in labels]]), np.array([[self.offset_m[a] for a in labels]]))
            for a in arrays:
                a.setflags(write=False)
            self._own_map[labels] = arrays
        return arrays

    def _epoch(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> _Epoch | None:
        t = inputs.t_ns
        obs = [o for o in inputs.latest.values() if (t - o.t_ns) * 1e-9 <= self.p.max_range_age_s]
        z = inputs.height.z_m if inputs.height is not None and math.isfinite(inputs.height.z_m) else None
        n_free = 2 if z is not None else 3
        if len(obs) <= n_free:
            return None
        speed = 0.0
        if previous is not None and estimate.t_ns > previous.t_ns:
            moved = estimate.p_m - previous.p_m
            step = math.sqrt(moved.dot(moved))  # = np.linalg.norm (its 1-D path); the hand's speed blurs older ranges
            speed = step / ((estimate.t_ns - previous.t_ns) * 1e-9) if math.isfinite(step) else 0.0
        labels = [o.anchor_id for o in obs]
        raw = np.array([o.range_m + self.offset_m[o.anchor_id] for o in obs])
        sd = np.sqrt(np.array([o.sd_m ** 2 + self.u2 + (speed * (t - o.t_ns) * 1e-9) ** 2 for o in obs]))
        dof = len(obs) - n_free
        cost = float(self._costs([None], labels, raw, sd, z)[0])
        window_cost = cost + sum(e.cost for e in self._window)
        window_dof = dof + sum(e.dof for e in self._window)
        self._first_ns = t if self._first_ns is None else self._first_ns
        starting = (t - self._first_ns) * 1e-9 < self.p.startup_s
        if not starting and window_cost <= chi2_bound(window_dof, self.p.alpha):
            return _Epoch(t, dof, cost, None)
        turn = [(self._next_swap + k) % len(self.swaps) for k in range(min(self.p.max_swaps_per_tick, len(self.swaps)))]
        self._next_swap = (turn[-1] + 1) % len(self.swaps)
        swap_costs = np.full(len(self.swaps), math.nan)
        swap_costs[turn] = self._costs([self.swaps[i] for i in turn], labels, raw, sd, z)
        return _Epoch(t, dof, cost, swap_costs)

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = self.p
        horizon = inputs.t_ns - int(p.window_s * 1e9)
        while self._window and self._window[0].t_ns <= horizon:
            self._window.popleft()
        epoch = self._epoch(inputs, estimate, previous)
        if epoch is not None:
            self._window.append(epoch)
        result = self._judge()
        if result.failed:
            self._held = (inputs.t_ns, result)
        elif self._held is not None and (inputs.t_ns - self._held[0]) * 1e-9 < p.hold_s:
            held = self._held[1]
            return CheckResult(self.name, held.status, result.value, result.limit, result.unit,
                               f"{held.reason} (held {p.hold_s:g} s)")
        return result

    def _judge(self) -> CheckResult:
        p = self.p
        if len(self._window) < p.min_epochs:
            return CheckResult.idle(self.name, math.nan, "cost")
        cost = sum(e.cost for e in self._window)
        bound = chi2_bound(sum(e.dof for e in self._window), p.alpha)
        fitted = [e for e in self._window if e.swap_costs is not None]
        if cost <= bound or not fitted:
            return CheckResult.passed(self.name, cost, bound, "cost")
        # each swap against the cell's map over the ticks at which that swap was fitted
        swap_costs = np.array([e.swap_costs for e in fitted])
        done = ~np.isnan(swap_costs)
        n = done.sum(axis=0)
        own = np.array([sum(e.cost for e, d in zip(fitted, done[:, i]) if d) for i in range(len(self.swaps))])
        swapped = np.where(done, swap_costs, 0.0).sum(axis=0)
        gain = np.where(n >= p.min_swap_epochs, own / np.maximum(swapped, 1e-9), 0.0)
        best = int(np.argmax(gain))
        if gain[best] < p.min_improvement:
            return CheckResult.passed(self.name, cost, bound, "cost")
        order = np.argsort(-gain, kind="stable")
        named = [self.swaps[i] for i in order if gain[i] * p.ambiguity_ratio >= gain[best]]
        which = " or ".join(f"{a} <-> {b}" for a, b in named)
        return CheckResult(self.name, Status.LOST, cost, bound, "cost",
                           f"anchor map miswired? {which} looks swapped (range cost {own[best]:.0f} under the cell's map, "
                           f"{swapped[best]:.0f} swapped, over {n[best]} fixes)")
