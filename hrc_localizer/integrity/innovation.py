"""Innovation consistency: are the ranges consistent with the estimate and its covariance?

Each accepted range is compared with the distance from its anchor to the estimate at the range's own time
(linear between the previous and the current tick's estimate): e = (r - |p - a|) / sqrt(h P h^T + sd^2 + u^2),
h the unit vector from the anchor, sd the anchor's range noise, u an unmodelled-error allowance.

NLOS makes ranges longer, by up to metres and often (docs/facts.md: positive, heavy-tailed), so only the short side
is evidence against the estimate: each range adds min(e, 0)^2, clipped at `clip_sigma`^2 so that one gross
short outlier (the RCV log has a 2.2 m one) cannot fail a window by itself. Without a fault the sum over a
window of n ranges is at most a chi-square variable with B ~ Binomial(n, 1/2) degrees of freedom; the window
fails (`degraded`, covariance scaled by the excess) above that mixture's (1 - alpha) quantile, and is gross
(`lost`) when a quarter of its ranges are more than `gross_sigma` short.

The long side gets one test: half the ranges of the last `long_window_s` (the reaction time), or 35 % of the
window's, more than `gross_sigma` longer than predicted is more NLOS at once than any clean run shows (at
most 36 % over 0.15 s and 19 % over 1 s on the simulated tasks and the real logs): ranges of a tag somewhere
else (`degraded`, held `long_hold_s`: the short window of a few ranges dips below half now and then).

The estimate has already used these ranges, so its residuals are smaller than true innovations: the test is
conservative (fewer false alarms, a little less sensitive), and needs no model of the estimator.
"""
from __future__ import annotations

import functools
import math
from collections import deque

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.frontend import TickInputs
from hrc_localizer.integrity.params import InnovationParams
from hrc_localizer.integrity.report import CheckResult

HALF_NORMAL_MEAN_SQUARE = 0.5  # E[min(e, 0)^2] for a standard normal e
# window sizes whose bound is worked out when the check is built (8 anchors at 16 Hz over 1 s; the paper
# cell's runs fill 8-80): the first bound imports scipy (0.5 s) and each new size is a root find (0.3 ms),
# which inside the loop stalled a recorded run's second 20 Hz tick by 0.35-0.8 s
PRECOMPUTED_WINDOW_RANGES = 128


@functools.lru_cache(maxsize=4096)
def short_side_bound(n: int, alpha: float) -> float:
    """The (1 - alpha) quantile of the sum of n values min(e_i, 0)^2, e_i independent standard normals:
    a chi-square with Binomial(n, 1/2) degrees of freedom (0 degrees: exactly 0)."""
    from scipy import optimize, special, stats

    dof = np.arange(1, n + 1)
    weight = stats.binom.pmf(dof, n, 0.5)

    def excess(x: float) -> float:
        return float(np.sum(weight * special.gammaincc(dof / 2.0, x / 2.0))) - alpha  # chi-square survival

    return float(optimize.brentq(excess, 1e-9, 50.0 * n + 100.0))


def position_at(t_ns: int, estimate: Estimate, previous: Estimate | None) -> np.ndarray:
    """The estimate's position at `t_ns`, linear between the previous and this tick (held outside them)."""
    if previous is None or not np.isfinite(previous.p_m).all() or estimate.t_ns <= previous.t_ns:
        return estimate.p_m
    w = min(max((t_ns - previous.t_ns) / (estimate.t_ns - previous.t_ns), 0.0), 1.0)
    return previous.p_m + w * (estimate.p_m - previous.p_m)


class RangeInnovation:
    name = "innovation"

    def __init__(self, cell: Cell, params: InnovationParams = InnovationParams()) -> None:
        self.p = params
        self.anchor_m = {a.id: np.array(a.position_m, float) for a in cell.anchors}
        self._window: deque[tuple[int, float, bool, bool]] = deque()  # (t_ns, clipped short e^2, gross short, gross long)
        self._long: tuple[int, CheckResult] | None = None  # the newest long-side detection (tick t_ns, result)
        for n in range(params.min_ranges, PRECOMPUTED_WINDOW_RANGES + 1):  # (cached for the process)
            short_side_bound(n, params.alpha)

    def observe(self, record) -> None:
        pass

    def _add(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> None:
        p = self.p
        u2, clip2 = p.unmodelled_sd_m ** 2, p.clip_sigma ** 2
        for o in inputs.new_ranges:
            d = position_at(o.t_ns, estimate, previous) - self.anchor_m[o.anchor_id]
            dist = math.sqrt(d.dot(d))  # = np.linalg.norm(d) (its 1-D path), without its dispatch
            if dist < 1e-6:
                continue
            h = d / dist
            e = (o.range_m - dist) / math.sqrt(float(h @ estimate.cov_m2 @ h) + o.sd_m ** 2 + u2)
            short = min(e, 0.0)
            self._window.append((o.t_ns, min(short * short, clip2), e < -p.gross_sigma, e > p.gross_sigma))

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = self.p
        usable = (estimate.status is not Status.LOST and np.isfinite(estimate.p_m).all()
                  and np.isfinite(estimate.cov_m2).all())
        if usable:
            self._add(inputs, estimate, previous)
        horizon = inputs.t_ns - int(p.window_s * 1e9)
        while self._window and self._window[0][0] <= horizon:
            self._window.popleft()
        n = len(self._window)
        if not usable or n < p.min_ranges:
            return CheckResult.idle(self.name, math.nan, "short NIS")
        total = sum(x for _, x, _, _ in self._window)
        bound = short_side_bound(n, p.alpha)
        gross = sum(1 for _, _, g, _ in self._window if g)
        if gross >= p.gross_fraction * n:
            return CheckResult(self.name, Status.LOST, total, bound, "short NIS",
                               f"{gross} of {n} ranges in {p.window_s:g} s more than {p.gross_sigma:g} sd shorter than the estimate predicts")
        if total > bound:
            return CheckResult(self.name, Status.DEGRADED, total, bound, "short NIS",
                               f"ranges inconsistent with the estimate (short-side NIS {total:.0f} > {bound:.0f} over {n} ranges)",
                               cov_scale=total / (HALF_NORMAL_MEAN_SQUARE * n))
        recent = [g for t, _, _, g in self._window if t > inputs.t_ns - int(p.long_window_s * 1e9)]
        long_all = [g for *_, g in self._window]
        for span_s, flags, fraction in ((p.long_window_s, recent, p.long_fraction), (p.window_s, long_all, p.long_fraction_window)):
            if len(flags) >= p.long_min_ranges and sum(flags) >= fraction * len(flags):
                result = CheckResult(self.name, Status.DEGRADED, total, bound, "short NIS",
                                     f"{sum(flags)} of {len(flags)} ranges in {span_s:g} s more than {p.gross_sigma:g} sd "
                                     "longer than the estimate predicts: more NLOS at once than a cell shows")
                self._long = (inputs.t_ns, result)
                return result
        if self._long is not None and (inputs.t_ns - self._long[0]) * 1e-9 < p.long_hold_s:
            return self._long[1]
        return CheckResult.passed(self.name, total, bound, "short NIS")
