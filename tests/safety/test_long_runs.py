"""A drifting tag barometer over a minute, judged by the truth.

The campaign's runs last 20 s. Its tag-barometer drift (scenarios/data/campaign.toml: normal, sd 3 Pa/min)
moves the barometric height by at most ~0.2 m in that time. Over 60 s the same draw moves it by 0.5 m, and
every estimator follows it: with two barometers z comes from the barometric height fusion. Before the
`height_fit` check widened z (docs/integrity.md) the recommended estimator's z sd stayed about 0.1 m while
its z error grew to 0.45 m, and Z_d (then on the covariance's largest axis) missed the hand on 2 % of the
ticks of this world. Since Z_d is sized along the hand-robot normal, which is nearly horizontal here, the z
error no longer reaches Z_d with or without the widening; what the widening keeps honest is the z variance,
which Z_d uses wherever the normal has a z component (the hand above or below a part of the arm). The
controls: the same world without the drift, and the same world with the widening turned off, whose z error
then leaves the 99.9 % one-sided bound of its own z sd ten times as often.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hrc_localizer.campaign.plan import plan
from hrc_localizer.runtime.headless import run_headless
from hrc_localizer.runtime.inputs import RunInputs, RunOptions, inputs_for
from robot_bridge.ssm import SsmParams

ZD_OUTSIDE_TARGET = 0.001  # issue 12's Z_d coverage target: the true hand outside Z_d on at most 0.1 % of ticks


def _world(drift_pa_per_min: float | None = None) -> RunOptions:
    """Run 2 of `campaign --scenarios occluded-approach --seed 7 --duration 60` (its draw: -6.2 Pa/min)."""
    task = plan(["occluded-approach"], 3, 7, ["recommended"], 60.0)[2]
    overrides = dict(task.overrides)
    if drift_pa_per_min is not None:
        overrides["baro__tag_drift_pa_per_min"] = drift_pa_per_min
    return RunOptions(scenario=task.scenario, seed=task.run_seed, duration_s=60.0, overrides=overrides, plot=False)


def _without_widening(inputs: RunInputs) -> RunInputs:
    integrity = inputs.spec.integrity
    height_fit = dataclasses.replace(integrity.height_fit, widen_above_m=None)
    spec = dataclasses.replace(inputs.spec, integrity=dataclasses.replace(integrity, height_fit=height_fit))
    return dataclasses.replace(inputs, spec=spec)


def test_this_world_draws_a_large_tag_barometer_drift():
    assert _world().overrides["baro__tag_drift_pa_per_min"] == pytest.approx(-6.18, abs=0.01)


def test_without_the_drift_the_same_minute_keeps_the_hand_inside_z_d():
    summary = run_headless(inputs_for(_world(drift_pa_per_min=0.0)))
    assert summary["violations"] == 0
    assert summary["zd_outside_fraction"] <= ZD_OUTSIDE_TARGET


def test_a_drifting_tag_barometer_over_a_minute_keeps_the_hand_inside_z_d():
    summary = run_headless(inputs_for(_world()))
    assert summary["violations"] == 0
    assert summary["zd_outside_fraction"] <= ZD_OUTSIDE_TARGET


def _z_outside_fraction(trace) -> float:
    """Fraction of the estimates whose true z error exceeds 3.09 times their z sd (the calibrated covariance
    the monitor sees)."""
    t, p, cov = np.asarray(trace.est_t_ns), np.asarray(trace.est_p, float), np.asarray(trace.est_cov, float)
    truth_t, truth_p = np.asarray(trace.truth_t_ns), np.asarray(trace.truth_p, float)
    inside = (t >= truth_t[0]) & (t <= truth_t[-1])
    err_z = p[inside, 2] - np.interp(t[inside], truth_t, truth_p[:, 2])
    return float(np.mean(np.abs(err_z) > SsmParams().z_d_k_along * np.sqrt(cov[inside, 2, 2])))


def test_without_the_z_widening_the_drift_leaves_the_z_variance_overconfident():
    widened, plain = [], []
    run_headless(inputs_for(_world()), trace_out=widened)
    run_headless(_without_widening(inputs_for(_world())), trace_out=plain)
    with_it, without = _z_outside_fraction(widened[0]), _z_outside_fraction(plain[0])
    # 1.6 % and 27.7 % when measured (24 Dec 2026; the widening follows a 5 s median, so it lags the drift)
    assert without > 0.1 and with_it < without / 10
