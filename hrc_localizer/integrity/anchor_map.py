"""Miswired anchor map: are the ranges better explained with two anchors' ids swapped?

At every tick the newest ranges (at most `max_range_age_s` old) are fitted with a least-squares fix (at the
fused height when there is one) under the cell's map and under every pairwise swap of two anchors, each
swapped range corrected with the offset of the anchor it is assumed to come from. The robust (Huber) costs
are summed over a sliding window. The cell's map is called miswired (`lost`, naming the swap) when its cost
is beyond its chi-square bound and a swap explains the ranges `min_improvement` times better. This works
from the first second of data (start-up) and at any time after.

What it cannot see: a swap that maps the anchor layout onto itself. In the paper's square cell, swapping
the diagonal anchors A and C reflects the whole problem about the B-D diagonal: the swapped ranges fit the
mirrored hand position exactly, and only the two anchors' different range offsets (and the innovation
check, as the filter follows a mirrored trajectory) give it away. docs/integrity.md has the numbers.
"""
from __future__ import annotations

import functools
import itertools
import math
from collections import deque

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.wls import gauss_newton, start_point
from hrc_localizer.frontend import TickInputs
from hrc_localizer.integrity.params import AnchorMapParams, InnovationParams
from hrc_localizer.integrity.report import CheckResult

Swap = tuple[str, str] | None  # None: the cell's own map


@functools.lru_cache(maxsize=4096)
def chi2_bound(dof: int, alpha: float) -> float:
    from scipy import stats
    return float(stats.chi2.isf(alpha, dof))


def huber(e: np.ndarray, k: float) -> np.ndarray:
    """Huber's cost, e^2 inside +-k and linear outside (so one NLOS range weighs at most linearly)."""
    a = np.abs(e)
    return np.where(a <= k, e * e, 2.0 * k * a - k * k)


def _describe(swap: Swap) -> str:
    return "the cell's map" if swap is None else f"{swap[0]} <-> {swap[1]}"


class AnchorMapCheck:
    name = "anchor_map"

    def __init__(self, cell: Cell, params: AnchorMapParams = AnchorMapParams(),
                 unmodelled_sd_m: float = InnovationParams().unmodelled_sd_m) -> None:
        self.p = params
        self.u2 = unmodelled_sd_m ** 2
        self.anchor_m = {a.id: np.array(a.position_m, float) for a in cell.anchors}
        self.offset_m = {a.id: a.range_offset_m for a in cell.anchors}
        self.hypotheses: tuple[Swap, ...] = (None, *itertools.combinations(cell.anchor_ids, 2))
        self._window: deque[tuple[int, int, np.ndarray]] = deque()  # (t_ns, dof, cost per hypothesis)
        self._held: tuple[int, CheckResult] | None = None

    def observe(self, record) -> None:
        pass

    def _epoch(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> tuple[int, np.ndarray] | None:
        t = inputs.t_ns
        obs = [o for o in inputs.latest.values() if (t - o.t_ns) * 1e-9 <= self.p.max_range_age_s]
        z = inputs.height.z_m if inputs.height is not None and math.isfinite(inputs.height.z_m) else None
        n_free = 2 if z is not None else 3
        if len(obs) <= n_free:
            return None
        speed = 0.0
        if previous is not None and estimate.t_ns > previous.t_ns:
            step = float(np.linalg.norm(estimate.p_m - previous.p_m))  # the hand's speed blurs older ranges
            speed = step / ((estimate.t_ns - previous.t_ns) * 1e-9) if math.isfinite(step) else 0.0
        labels = [o.anchor_id for o in obs]
        raw = np.array([o.range_m + self.offset_m[o.anchor_id] for o in obs])
        sd = np.sqrt(np.array([o.sd_m ** 2 + self.u2 + (speed * (t - o.t_ns) * 1e-9) ** 2 for o in obs]))
        costs = np.empty(len(self.hypotheses))
        for i, swap in enumerate(self.hypotheses):
            source = labels if swap is None else [swap[1] if a == swap[0] else swap[0] if a == swap[1] else a for a in labels]
            anchors = np.array([self.anchor_m[a] for a in source])
            ranges = raw - np.array([self.offset_m[a] for a in source])
            fit = gauss_newton(anchors, ranges, sd, start_point(anchors, ranges, z), z_fixed_m=z)
            costs[i] = float(np.sum(huber(fit.residuals_m / sd, self.p.huber_k))) if np.all(np.isfinite(fit.p_m)) else math.inf
        return len(obs) - n_free, costs

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = self.p
        epoch = self._epoch(inputs, estimate, previous)
        if epoch is not None:
            self._window.append((inputs.t_ns, *epoch))
        horizon = inputs.t_ns - int(p.window_s * 1e9)
        while self._window and self._window[0][0] <= horizon:
            self._window.popleft()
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
        dof = sum(d for _, d, _ in self._window)
        total = np.sum([c for *_, c in self._window], axis=0)
        bound = chi2_bound(dof, p.alpha)
        best = 1 + int(np.argmin(total[1:]))
        if total[0] <= bound or total[0] < p.min_improvement * total[best]:
            return CheckResult.passed(self.name, float(total[0]), bound, "cost")
        swap = self.hypotheses[best]
        return CheckResult(self.name, Status.LOST, float(total[0]), bound, "cost",
                           f"anchor map miswired? {_describe(swap)} looks swapped (range cost {total[0]:.0f} under "
                           f"the cell's map, {total[best]:.0f} with {_describe(swap)}, over {len(self._window)} fixes)")
