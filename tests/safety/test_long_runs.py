"""A drifting tag barometer over a minute: a known gap, pinned by the truth.

The campaign's runs last 20 s. Its tag-barometer drift (scenarios/data/campaign.toml: normal, sd 3 Pa/min)
moves the barometric height by at most ~0.2 m in that time. Over 60 s the same draw moves it by 0.5 m. Every
estimator follows it: with two barometers z comes from the barometric height fusion. The recommended
estimator's z sd stays about 0.1 m while its z error grows to 0.45 m (docs/NOTES.md). Judged by the truth, Z_d then misses the hand on 2 % of the ticks. The control run is the
same world with the drift set to zero, and it keeps the hand inside Z_d: the drift is the cause.
"""
from __future__ import annotations

import pytest

from hrc_localizer.campaign.plan import plan
from hrc_localizer.runtime.headless import run_headless
from hrc_localizer.runtime.inputs import RunOptions, inputs_for

ZD_OUTSIDE_TARGET = 0.001  # issue 12's Z_d coverage target: the true hand outside Z_d on at most 0.1 % of ticks


def _world(drift_pa_per_min: float | None = None) -> RunOptions:
    """Run 2 of `campaign --scenarios occluded-approach --seed 7 --duration 60` (its draw: -6.2 Pa/min)."""
    task = plan(["occluded-approach"], 3, 7, ["recommended"], 60.0)[2]
    overrides = dict(task.overrides)
    if drift_pa_per_min is not None:
        overrides["baro__tag_drift_pa_per_min"] = drift_pa_per_min
    return RunOptions(scenario=task.scenario, seed=task.run_seed, duration_s=60.0, overrides=overrides, plot=False)


def test_this_world_draws_a_large_tag_barometer_drift():
    assert _world().overrides["baro__tag_drift_pa_per_min"] == pytest.approx(-6.18, abs=0.01)


def test_without_the_drift_the_same_minute_keeps_the_hand_inside_z_d():
    summary = run_headless(inputs_for(_world(drift_pa_per_min=0.0)))
    assert summary["violations"] == 0
    assert summary["zd_outside_fraction"] <= ZD_OUTSIDE_TARGET


@pytest.mark.xfail(strict=True, reason="known gap (docs/NOTES.md): a tag-barometer drift of -6 Pa/min over 60 s "
                                       "moves every estimator's height by 0.45 m while its z sd stays ~0.1 m")
def test_a_drifting_tag_barometer_over_a_minute_keeps_the_hand_inside_z_d():
    summary = run_headless(inputs_for(_world()))
    assert summary["violations"] == 0  # (it holds: the arm is stopped or slow whenever the hand is close)
    assert summary["zd_outside_fraction"] <= ZD_OUTSIDE_TARGET
