"""Scenario regression: every scenario runs end to end (first 8 s, seed 1) and its summary stays within
tolerances of the stored baseline (tests/data/runtime_baselines.json; refresh with
`python -m tests.runtime.scenario_runs --write` when a change is intended, and say why in the commit)."""
from __future__ import annotations

import json

import pytest

from tests.runtime.scenario_runs import BASELINES, CASES, case_id, run_case

BASE = json.loads(BASELINES.read_text())["cases"]


@pytest.mark.parametrize("scenario, method", CASES, ids=[case_id(*c) for c in CASES])
def test_scenario_against_baseline(scenario, method, tmp_path):
    got = run_case(scenario, method, tmp_path)
    ref = BASE[case_id(scenario, method)]
    assert got["method"] == ref["method"]
    assert got["deadline_misses"] == 0  # simulated time: every tick on its deadline
    assert got["robot_faults"] == 0
    if scenario.startswith("task"):
        assert got["violations"] == 0 == ref["violations"]
        assert got["min_separation_m"] == pytest.approx(ref["min_separation_m"], abs=0.05)
        assert abs(got["cycles_completed"] - ref["cycles_completed"]) <= 1
    else:
        assert got["violations"] is None and got["min_separation_m"] is None  # the tag is on the robot
    assert got["stopped_fraction"] == pytest.approx(ref["stopped_fraction"], abs=0.05)
    assert got["scaled_fraction"] == pytest.approx(ref["scaled_fraction"], abs=0.05)
    assert got["estimate_rmse_m"] == pytest.approx(ref["estimate_rmse_m"], abs=max(0.03, 0.5 * ref["estimate_rmse_m"]))
