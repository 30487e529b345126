"""Weighted least squares on the ranges (Gauss-Newton), the paper's traditional baseline.

With a fused height the fix is 2-D (x, y) at that height, as in the paper ("combined with the
multi-sensor fusion height"); without one, all three coordinates are solved (non-coplanar anchors).
Weights are 1 / sd^2 of each anchor's range noise (cell file `range_sd_m`, written by `calibrate`).
The covariance is (J^T W J)^-1 with the height variance in z.

`robust=True` gives the *robust snapshot fix* the recommended estimator is supervised by: the same
Gauss-Newton reweighted by an asymmetric Huber weight (iteratively reweighted least squares; a range much
longer than the fit, the NLOS case, is down-weighted sooner than a short one), with the covariance of the
reweighted fit. It depends on the current tick's ranges only, so it cannot drift.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import LOST_VARIANCE_M2, Estimate, Status
from hrc_localizer.frontend import TickInputs


@dataclass(frozen=True)
class GaussNewtonResult:
    p_m: np.ndarray          # (3,)
    cov_m2: np.ndarray | None  # (3, 3); None when not asked for
    residuals_m: np.ndarray  # measured - predicted range per anchor used
    converged: bool
    condition: float         # ratio of largest to smallest eigenvalue of the information matrix (nan: not asked)


# added to a fix's information matrix: keeps the solve defined at a singular point (2-D fix at a fixed
# height, 3-D fix); shared by every Gauss-Newton fix in the package, read-only
RIDGE_XY = 1e-9 * np.eye(2)
RIDGE_XYZ = 1e-9 * np.eye(3)
RIDGE_XY.setflags(write=False)
RIDGE_XYZ.setflags(write=False)


def gauss_newton(anchors_m: np.ndarray, ranges_m: np.ndarray, sd_m: np.ndarray, p0_m: np.ndarray,
                 z_fixed_m: float | None = None, iterations: int = 10, tol_m: float = 1e-4,
                 covariance: bool = True) -> GaussNewtonResult:
    """Minimise sum(((|p - a_i| - r_i) / sd_i)^2). With `z_fixed_m` only x, y are free. `covariance` False
    leaves out the covariance and condition (an eigen-decomposition and a pseudo-inverse) of a fit whose
    position and residuals are all that is needed."""
    p = np.array(p0_m, dtype=float)
    if z_fixed_m is not None:
        p[2] = z_fixed_m
    free = slice(0, 2) if z_fixed_m is not None else slice(0, 3)
    w = 1.0 / np.square(sd_m)
    converged = False
    ridge = RIDGE_XY if z_fixed_m is not None else RIDGE_XYZ
    for _ in range(iterations):
        diff = p - anchors_m
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        dist = np.maximum(dist, 1e-6)
        jac = (diff / dist[:, None])[:, free]
        res = ranges_m - dist
        info = jac.T @ (jac * w[:, None])
        grad = jac.T @ (w * res)
        try:
            step = np.linalg.solve(info + ridge, grad)
        except np.linalg.LinAlgError:
            break
        p[free] += step
        if np.abs(step).max() < tol_m:
            converged = True
            break
    diff = p - anchors_m
    dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", diff, diff)), 1e-6)
    if not covariance:
        return GaussNewtonResult(p, None, ranges_m - dist, converged, float("nan"))
    jac = (diff / dist[:, None])[:, free]
    info = jac.T @ (jac * w[:, None])
    eig = np.linalg.eigvalsh(info)
    cond = float(eig[-1] / max(eig[0], 1e-12))
    cov = np.zeros((3, 3))
    cov[free, free] = np.linalg.pinv(info) if eig[0] > 1e-12 else np.eye(info.shape[0]) * LOST_VARIANCE_M2
    return GaussNewtonResult(p, cov, ranges_m - dist, converged, cond)


HUBER_K_LONG = 1.5      # robust fix: normalised residuals beyond this (range longer than the fit) are down-weighted
HUBER_K_SHORT = 2.5     # ... and beyond this for ranges shorter than the fit
IRLS_ROUNDS = 3         # reweighting rounds of the robust fix


def robust_gauss_newton(anchors_m: np.ndarray, ranges_m: np.ndarray, sd_m: np.ndarray, p0_m: np.ndarray,
                        z_fixed_m: float | None = None) -> GaussNewtonResult:
    """`gauss_newton` with asymmetric Huber reweighting (IRLS): each round inflates the sd of a range
    whose normalised residual exceeds the Huber threshold by |e| / k, then refits from the last fit (only
    the last fit's covariance is computed)."""
    sd_nominal = np.asarray(sd_m, float)
    fit = gauss_newton(anchors_m, ranges_m, sd_nominal, p0_m, z_fixed_m, covariance=IRLS_ROUNDS == 0)
    for i in range(IRLS_ROUNDS):
        e = fit.residuals_m / sd_m
        k = np.where(e > 0, HUBER_K_LONG, HUBER_K_SHORT)
        sd = sd_nominal * np.sqrt(np.maximum(np.abs(e) / k, 1.0))
        fit = gauss_newton(anchors_m, ranges_m, sd, fit.p_m, z_fixed_m, covariance=i == IRLS_ROUNDS - 1)
    return fit


def linear_fix(anchors_m: np.ndarray, ranges_m: np.ndarray, z_m: float | None) -> np.ndarray | None:
    """Closed-form multilateration (differences of squared ranges) for a starting point; None when the
    anchors do not determine it."""
    if z_m is not None:
        # ranges projected to the tag's height: horizontal problem
        rh2 = ranges_m ** 2 - (z_m - anchors_m[:, 2]) ** 2
        a = anchors_m[:, :2]
        rhs = rh2[0] - rh2[1:] + np.sum(a[1:] ** 2, axis=1) - np.sum(a[0] ** 2)
        mat = 2.0 * (a[1:] - a[0])
        sol, *_ = np.linalg.lstsq(mat, rhs, rcond=None)
        return np.array([sol[0], sol[1], z_m]) if np.all(np.isfinite(sol)) else None
    if len(anchors_m) < 4:
        return None
    a = anchors_m
    rhs = ranges_m[0] ** 2 - ranges_m[1:] ** 2 + np.sum(a[1:] ** 2, axis=1) - np.sum(a[0] ** 2)
    mat = 2.0 * (a[1:] - a[0])
    if np.linalg.matrix_rank(mat) < 3:
        return None
    sol, *_ = np.linalg.lstsq(mat, rhs, rcond=None)
    return sol if np.all(np.isfinite(sol)) else None


def mirror_inflated(cov_m2: np.ndarray, p_m: np.ndarray, plane_z_m: float) -> np.ndarray:
    """Coplanar anchors see a tag and its mirror image in the anchor plane identically: without another
    height source, z is only known up to that reflection, so its variance is at least the squared
    distance to the plane."""
    cov = cov_m2.copy()
    cov[2, 2] = max(cov[2, 2], (p_m[2] - plane_z_m) ** 2)
    return cov


def start_point(anchors_m: np.ndarray, ranges_m: np.ndarray, z_m: float | None) -> np.ndarray:
    """A Gauss-Newton starting point: the closed-form fix when the anchors determine one, else the anchor
    centroid, moved 1 m off the anchor plane toward the room (below anchors mounted high, above anchors
    near the floor) when z is free, because in the plane itself the z Jacobian is zero."""
    p0 = linear_fix(anchors_m, ranges_m, z_m)
    if p0 is not None:
        return p0
    p0 = anchors_m.mean(axis=0)
    if z_m is not None:
        p0[2] = z_m
    else:
        p0[2] += -1.0 if p0[2] > 1.0 else 1.0
    return p0


class WlsEstimator:
    method = "wls"

    def __init__(self, cell: Cell, max_condition: float = 1e4, robust: bool = False) -> None:
        self.cell = cell
        self.robust = robust
        if robust:
            self.method = "robust-wls"
        self.positions = {a.id: np.array(a.position_m) for a in cell.anchors}
        self.plane_z_m = float(cell.positions_m()[:, 2].mean())
        self.max_condition = max_condition
        self.side = cell.room_side  # anchors on one line: the room's side of it (hrc_localizer/anchor_line.py)
        self._last: np.ndarray | None = None
        self._anchor_rows: dict[tuple[str, ...], np.ndarray] = {}  # anchor ids -> their positions (n, 3), m

    def _anchors_m(self, anchor_ids: tuple[str, ...]) -> np.ndarray:
        """The positions of `anchor_ids` as rows (read-only; built once per set of anchors in range)."""
        rows = self._anchor_rows.get(anchor_ids)
        if rows is None:
            rows = np.array([self.positions[a] for a in anchor_ids])
            rows.setflags(write=False)
            self._anchor_rows[anchor_ids] = rows
        return rows

    def step(self, inputs: TickInputs) -> Estimate:
        return self.solve(inputs.t_ns, inputs)

    def solve(self, t_ns: int, inputs: TickInputs) -> Estimate:
        obs = list(inputs.latest.values())
        h = inputs.height
        if len(obs) < 3:
            return Estimate.lost(t_ns, self.method, f"{len(obs)} fresh ranges: too few for a fix", self._last)
        anchors = self._anchors_m(tuple(o.anchor_id for o in obs))
        ranges = np.array([o.range_m for o in obs])
        sd = np.array([o.sd_m for o in obs])
        z = h.z_m if h is not None else None
        p0 = self._last if self._last is not None else start_point(anchors, ranges, z)
        if z is not None:
            p0 = np.array([p0[0], p0[1], z])
        if self.side is not None:
            p0 = self.side.start(p0)
        fit = (robust_gauss_newton if self.robust else gauss_newton)(anchors, ranges, sd, p0, z_fixed_m=z)
        p, cov = fit.p_m, fit.cov_m2
        if self.side is not None:
            p, cov = self.side.folded(p, cov)
        if h is not None:
            cov[2, 2] = h.var_m2
        reasons = []
        status = Status.OK
        if fit.condition > self.max_condition or not np.isfinite(p).all():
            return Estimate.lost(t_ns, self.method, "geometry cannot support a fix", self._last)
        if h is None and self.cell.is_coplanar():
            reasons.append("coplanar anchors without barometer: z weakly observable")
            status = Status.DEGRADED
            cov = mirror_inflated(cov, p, self.plane_z_m)
        self._last = p
        return Estimate(t_ns, p, cov, status, self.method, "; ".join(reasons))
