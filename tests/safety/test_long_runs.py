"""A drifting tag barometer over a minute, judged by the truth.

The campaign's runs last 20 s. Its tag-barometer drift (scenarios/data/campaign.toml: normal, sd 3 Pa/min)
moves the barometric height by at most ~0.2 m in that time. Over 60 s the same draw moves it by 0.5 m, and
every estimator follows it: with two barometers z comes from the barometric height fusion. Before the
`height_fit` check widened z (docs/integrity.md) the recommended estimator's z sd stayed about 0.1 m while
its z error grew to 0.45 m, and Z_d missed the hand on 2 % of the ticks of this world. Two defences now
cover it, each enough alone: that widening, and the fused estimate's protection covariance
(`FusionParams.protection_covariance`), which sizes Z_d from the filter's covariance about the fused point.
The controls: the same world without the drift, each defence turned off alone (the hand stays inside), and
both turned off, which must miss (so the two are what keep the hand inside Z_d).
"""
from __future__ import annotations

import dataclasses

import pytest

from hrc_localizer.campaign.plan import plan
from hrc_localizer.estimators import fused
from hrc_localizer.runtime.headless import run_headless
from hrc_localizer.runtime.inputs import RunInputs, RunOptions, inputs_for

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


@pytest.fixture
def without_protection_covariance(monkeypatch):
    """The recommended estimator built with Z_d sized from the estimate's own covariance."""
    class OwnCovariance(fused.EkfWithLearned):
        def __init__(self, ekf, learned, **kwargs):
            super().__init__(ekf, learned, params=fused.FusionParams(protection_covariance=False), **kwargs)
    monkeypatch.setattr(fused, "EkfWithLearned", OwnCovariance)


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


def test_without_the_z_widening_the_protection_covariance_keeps_the_hand_inside_z_d():
    summary = run_headless(_without_widening(inputs_for(_world())))
    assert summary["violations"] == 0
    assert summary["zd_outside_fraction"] <= ZD_OUTSIDE_TARGET


def test_without_the_protection_covariance_the_z_widening_keeps_the_hand_inside_z_d(without_protection_covariance):
    summary = run_headless(inputs_for(_world()))
    assert summary["violations"] == 0
    assert summary["zd_outside_fraction"] <= ZD_OUTSIDE_TARGET  # 0.010 % when measured (25 Dec 2026)


def test_without_both_the_drift_takes_the_hand_outside_z_d(without_protection_covariance):
    summary = run_headless(_without_widening(inputs_for(_world())))
    assert summary["zd_outside_fraction"] > 10 * ZD_OUTSIDE_TARGET  # 17 % when measured (25 Dec 2026)
