"""Barometric height against the ranges: do the anchors agree with the height the estimator is given?

The fused height (eq. 1-4) is the base barometer's `base_height_m` plus the barometric height difference,
minus the tag barometer's `tag_offset_m`. A `base_height_m` measured wrong, or a pair of barometers never
zeroed side by side (two MS5611 differ by up to 25 m until they are), shifts every height by the same
amount, with plausible pressures and a confident covariance. The estimators trust the barometers for z
(the paper's coplanar anchors carry little vertical information), and the ranges the shift leaves long or
short are absorbed as NLOS and as the tag's common range offset: in the paper cell a `base_height_m` 0.5 m
off gives 0.5 m RMSE with the true hand outside Z_d on 31-57 % of the monitor's ticks, `ok` 95-99 % of the
time (task3 seed 11, 40 s, `run --log`).

Where the anchors do see height (the tag well off their plane), the ranges alone fix z. At every tick the
newest ranges (`max_range_age_s`) get a 3-D fix (Gauss-Newton from the estimate, Huber-reweighted against
NLOS) and its vertical sd from the fix's information; a tick whose sd is above `max_fix_sd_m` carries no
vertical information and is left out. Over a window of `window_s` the median of (fix z - fused z) over the
informative ticks is the disagreement; beyond `limit_m` on at least `min_epochs` ticks the estimate is
`degraded` with that much variance added, the reason naming the likely cause. A calibration error does not
heal: the verdict stands until the disagreement is back below half the limit.

Below the limit the check passes, but a disagreement d beyond `widen_above_m` = a (the ranges' own clean bias:
NLOS moves their height by up to about 0.3 m in the paper cell) adds d^2 - a^2 to the z variance: the share
of the disagreement the fix's own bias does not explain, so the z sd reaches about |d| soon above a.
A tag barometer that drifts against the base one (it warms on the hand) moves the fused height by metres per
hour with a confident covariance; the ranges see it long before it reaches the limit (docs/integrity.md).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.wls import RIDGE_XYZ
from hrc_localizer.frontend import TickInputs
from hrc_localizer.integrity.params import HeightFitParams
from hrc_localizer.integrity.report import CheckResult

GN_ITERATIONS = 4  # from the estimate (a few cm off): the fix converges in 2-3


def robust_fix(anchors_m: np.ndarray, ranges_m: np.ndarray, sd_m: np.ndarray, p0_m: np.ndarray,
               huber_k: float) -> tuple[np.ndarray, float]:
    """(3-D fix, its vertical sd) in m: Gauss-Newton on the ranges, each reweighted by Huber's weight of its
    residual in sd (NLOS ranges are long by up to metres); sd inf when the geometry cannot say z."""
    p = np.array(p0_m, dtype=float)
    w0 = 1.0 / np.square(sd_m)
    sqrt_w0 = np.sqrt(w0)
    info = np.zeros((3, 3))
    for _ in range(GN_ITERATIONS):
        diff = p - anchors_m
        dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", diff, diff)), 1e-6)
        jac = diff / dist[:, None]
        res = ranges_m - dist
        u = np.abs(res) * sqrt_w0
        w = w0 * np.minimum(1.0, huber_k / np.maximum(u, 1e-12))
        info = jac.T @ (jac * w[:, None])
        try:
            p += np.linalg.solve(info + RIDGE_XYZ, jac.T @ (w * res))
        except np.linalg.LinAlgError:
            return p, math.inf
    try:
        var_z = float(np.linalg.inv(info)[2, 2])
    except np.linalg.LinAlgError:
        return p, math.inf
    return p, math.sqrt(var_z) if var_z > 0.0 else math.inf


class HeightFit:
    """The check (see module doc). Idle without a fused height, with fewer than four ranges, or while the
    anchors carry no vertical information."""

    name = "height_fit"

    def __init__(self, cell: Cell, params: HeightFitParams = HeightFitParams(), unmodelled_sd_m: float = 0.0) -> None:
        self.p = params
        self.anchor_m = {a.id: np.array(a.position_m, float) for a in cell.anchors}
        self.u2 = unmodelled_sd_m ** 2
        self._window: deque[tuple[int, float]] = deque()  # (t_ns, fix z - fused z) of informative ticks
        self._held: CheckResult | None = None

    def observe(self, record) -> None:
        pass

    def _disagreement(self, inputs: TickInputs, estimate: Estimate) -> float | None:
        """fix z - fused z at this tick (m), None when the tick cannot tell."""
        h = inputs.height
        if h is None or not math.isfinite(h.z_m) or not np.isfinite(estimate.p_m).all():
            return None
        t = inputs.t_ns
        obs = [o for o in inputs.latest.values() if (t - o.t_ns) * 1e-9 <= self.p.max_range_age_s]
        if len(obs) < 4:
            return None
        anchors = np.array([self.anchor_m[o.anchor_id] for o in obs])
        ranges = np.array([o.range_m for o in obs])
        sd = np.sqrt(np.array([o.sd_m ** 2 for o in obs]) + self.u2)
        fix, sd_z = robust_fix(anchors, ranges, sd, estimate.p_m, self.p.huber_k)
        if not sd_z <= self.p.max_fix_sd_m or not np.isfinite(fix).all():
            return None
        return float(fix[2] - h.z_m)

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = self.p
        d = self._disagreement(inputs, estimate)
        if d is not None:
            self._window.append((inputs.t_ns, d))
        horizon = inputs.t_ns - int(p.window_s * 1e9)
        while self._window and self._window[0][0] <= horizon:
            self._window.popleft()
        if len(self._window) < p.min_epochs:
            return self._held or CheckResult.idle(self.name, p.limit_m, "m")
        offset = float(np.median([x for _, x in self._window]))
        if abs(offset) > p.limit_m:
            self._held = CheckResult(
                self.name, Status.DEGRADED, offset, p.limit_m, "m",
                f"barometric height contradicted by the ranges: they put the hand {offset:+.2f} m from it "
                f"(median over {len(self._window)} fixes in {p.window_s:g} s); base_height_m or "
                "barometer.tag_offset_m wrong? (hrc-localizer calibrate measures the offset)", var_add_m2=offset * offset)
            return self._held
        if self._held is not None and abs(offset) >= p.limit_m / 2.0:
            return self._held
        self._held = None
        unexplained_m2 = 0.0 if p.widen_above_m is None else offset * offset - p.widen_above_m ** 2
        if unexplained_m2 <= 0.0:
            return CheckResult.passed(self.name, offset, p.limit_m, "m")
        return CheckResult(self.name, Status.OK, offset, p.limit_m, "m",
                           f"z variance widened by ({math.sqrt(unexplained_m2):.2f} m)^2: the ranges put the hand "
                           f"{offset:+.2f} m from the barometric height (median over {len(self._window)} fixes in "
                           f"{p.window_s:g} s)", z_var_add_m2=unexplained_m2)
