"""The calibration fit: the smallest honest (factor, floor), every group meeting the target."""
import numpy as np
import pytest

from hrc_localizer.uncertainty.fit import Terms, fit_calibration, floor_for, needed_floor_m, outside_fraction

K = 4.0  # a round chi quantile for hand-checkable numbers


def _terms(err, sigma, age=None):
    err = np.asarray(err, dtype=float)
    return Terms(err, np.broadcast_to(np.asarray(sigma, dtype=float), err.shape).copy(),
                 np.zeros_like(err) if age is None else np.asarray(age, dtype=float))


def test_needed_floor_is_what_closes_the_gap():
    # err 1.0 m, sigma 0.2 m, factor 1: k sigma = 0.8 m; floor^2 = (1/4)^2 - 0.2^2 -> 0.15 m
    t = _terms([1.0], 0.2)
    assert needed_floor_m(t, K, 1.0)[0] == pytest.approx(0.15)
    # the age term already covers part of the error: nothing needed
    assert needed_floor_m(_terms([1.0], 0.2, [0.3]), K, 1.0)[0] == 0.0


def test_floor_leaves_at_most_the_target_outside():
    rng = np.random.default_rng(1)
    t = _terms(rng.rayleigh(0.1, 20000) * 1.8, 0.1)  # errors 1.8 x what the covariance says
    floor = floor_for(t, K, 1.0, 0.001)
    assert outside_fraction(t, K, 1.0, floor) <= 0.001
    assert outside_fraction(t, K, 1.0, floor * 0.95) > 0.001  # and it is the smallest such floor


def test_the_floor_meets_the_target_whatever_the_rounding_at_its_boundary_tick():
    """Z_d recomputed from the boundary tick's needed floor could fall a rounding error short (76 of these
    2700 cases did before the margin)."""
    over = []
    for seed in range(300):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(1000, 5000))
        sigma = rng.uniform(0.02, 0.3, n)
        age = rng.uniform(0.0, 0.2, n) * (rng.random(n) < 0.5)
        t = Terms(np.linalg.norm(rng.normal(0.0, 1.0, (n, 3)), axis=1) * sigma * rng.uniform(0.5, 3.0), sigma, age)
        for factor in (1.0, 1.4, 2.2):
            for target in (0.0005, 0.001, 0.01):
                if outside_fraction(t, 4.03, factor, floor_for(t, 4.03, factor, target)) > target:
                    over.append((seed, factor, target))
    assert not over


def test_an_honest_covariance_is_left_alone():
    rng = np.random.default_rng(2)
    sigma = 0.05
    err = np.linalg.norm(rng.normal(0.0, sigma / 3 ** 0.5, (20000, 3)), axis=1)  # well inside k sigma
    fit = fit_calibration({"a": _terms(err, sigma)}, K, 0.001)
    assert fit.factor == 1.0 and fit.floor_m == 0.0


def test_a_scaled_error_is_fixed_by_the_factor_and_every_group_meets_the_target():
    rng = np.random.default_rng(3)
    sigma = rng.uniform(0.02, 0.3, 30000)
    err = np.linalg.norm(rng.normal(0.0, 1.0, (30000, 3)), axis=1) * sigma * 2.0  # 2 x over-confident
    small = _terms(rng.uniform(0.0, 0.01, 5000), 0.01)
    fit = fit_calibration({"scaled": Terms(err, sigma, np.zeros_like(err)), "small": small}, K, 0.001)
    # a floor cannot follow a sigma that varies 15-fold: the factor does the work
    assert 1.8 <= fit.factor <= 2.4 and fit.floor_m < 0.05
    assert all(f <= 0.001 for f in fit.outside_fraction.values())


def test_factor_never_below_one_and_no_ticks_refused():
    err = np.full(100, 0.001)
    fit = fit_calibration({"a": _terms(err, 1.0)}, K, 0.001)  # a covariance far too wide stays as it is
    assert fit.factor == 1.0
    with pytest.raises(ValueError, match="no ticks"):
        fit_calibration({"a": _terms([], 0.1)}, K, 0.001)
