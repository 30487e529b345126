"""Fitting the calibrated uncertainty model (`model.UncertaintyCalibration`) to per-tick errors.

At a monitor tick the true hand lies outside Z_d when

    err > k sqrt(factor^2 sigma^2 + floor^2) + v_h age

(err: the judged position's error along the judged pair's normal n, m, positive where the true hand is
closer to the robot; sigma: sqrt(n' P n) of the estimator's covariance P, m; k: the SSM confidence's
one-sided normal quantile, 3.09; v_h age: the age term of Z_d, m. With Z_d on the largest axis: err the
error's norm, sigma sqrt of P's largest eigenvalue, k the chi(3) quantile 4.03; the calibrated covariance
factor^2 P + floor^2 I has factor^2 sigma^2 + floor^2 in either sense). For a factor,
the smallest floor that keeps tick i inside is sqrt(max(0, ((err_i - v_h age_i) / k)^2 - factor^2 sigma_i^2)),
so the floor that keeps all but a fraction `target` of a group's ticks inside is a quantile of those. The
fit takes, for each factor on a grid, the largest such floor over the groups (every scenario class must
meet the target, not only their pool) and keeps the (factor, floor) with the smallest mean Z_d: the
narrowest honest bound, which costs the robot the least speed. The factor never goes below 1: the
calibration may widen what the estimator says, never narrow it.
"""
from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np

FACTOR_GRID = tuple(np.round(np.arange(1.0, 4.0001, 0.05), 2))  # candidate factors (dimensionless)


class Terms(NamedTuple):
    """Per-tick terms of one group (arrays of equal length): err_m, sigma_m, age_term_m (all m)."""

    err_m: np.ndarray
    sigma_m: np.ndarray
    age_term_m: np.ndarray


class Fit(NamedTuple):
    factor: float
    floor_m: float
    mean_zd_core_m: float  # mean of k sqrt(factor^2 sigma^2 + floor^2) over all ticks (m)
    outside_fraction: dict[str, float]  # per group, with the fitted model


BOUNDARY_MARGIN = 1e-9  # relative


def needed_floor_m(terms: Terms, k: float, factor: float) -> np.ndarray:
    """Per tick: the smallest floor (m) that keeps the true hand inside Z_d at `factor`."""
    excess = np.maximum(terms.err_m - terms.age_term_m, 0.0) / k
    return np.sqrt(np.maximum(excess ** 2 - (factor * terms.sigma_m) ** 2, 0.0))


def floor_for(terms: Terms, k: float, factor: float, target: float) -> float:
    """The smallest floor (m) that leaves at most `target` of the group's ticks outside Z_d. The tick at the
    boundary gets a relative 1e-9 more: Z_d recomputed from exactly its needed floor can land a rounding
    error short of its error and count it outside."""
    need = np.sort(needed_floor_m(terms, k, factor))[::-1]
    allowed = int(np.floor(target * len(need)))
    return float(need[allowed]) * (1.0 + BOUNDARY_MARGIN) if allowed < len(need) else 0.0


def outside_fraction(terms: Terms, k: float, factor: float, floor_m: float) -> float:
    """Fraction of the group's ticks with the true hand outside Z_d under (factor, floor_m)."""
    z_d = k * np.sqrt((factor * terms.sigma_m) ** 2 + floor_m ** 2) + terms.age_term_m
    return float(np.mean(terms.err_m > z_d)) if len(z_d) else 0.0


def fit_calibration(groups: Mapping[str, Terms], k: float, target: float,
                    factors=FACTOR_GRID) -> Fit:
    """The (factor, floor) with the smallest mean Z_d that leaves at most `target` (a fraction) of the
    ticks of every group outside Z_d. `ValueError` without ticks."""
    groups = {g: t for g, t in groups.items() if len(t.err_m)}
    if not groups:
        raise ValueError("no ticks to fit the uncertainty calibration on")
    sigma = np.concatenate([t.sigma_m for t in groups.values()])
    best = None
    for factor in factors:
        floor = max(floor_for(t, k, float(factor), target) for t in groups.values())
        cost = float(np.mean(k * np.sqrt((factor * sigma) ** 2 + floor ** 2)))
        if best is None or cost < best[2]:
            best = (float(factor), floor, cost)
    factor, floor, cost = best
    return Fit(factor, floor, cost, {g: outside_fraction(t, k, factor, floor) for g, t in groups.items()})
