"""Scenario regression: every scenario runs end to end (seed 1; drill tasks and arm scenarios 8 s, the
near-field scenarios 12 s with their event in the first robot cycle) and its summary equals the stored
baseline (tests/data/runtime_baselines.json): integers and strings exactly, floats within 1e-9 relative,
downstream of a learned model within its stated 1e-5 (tests/runtime/scenario_runs.py says why).

Regenerate with `python -m tests.runtime.scenario_runs --write` only for a deliberate behaviour change, named
in the commit message with the numbers that moved."""
from __future__ import annotations

import json

import pytest

from tests.runtime.scenario_runs import BASELINES, CASES, differences, float_tolerance, libraries, run_case

STORED = json.loads(BASELINES.read_text())
BASE = STORED["cases"]


def test_every_case_has_a_baseline_made_for_it():
    assert sorted(BASE) == sorted(c.id for c in CASES), "cases and baselines differ: regenerate with --write"
    for case in CASES:
        assert BASE[case.id]["case"] == case.definition(), f"{case.id}: the case changed since its baseline"


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_scenario_against_baseline(case, tmp_path):
    got = run_case(case, tmp_path)
    ref = BASE[case.id]["summary"]
    assert got["deadline_misses"] == 0  # simulated time: every tick on its deadline
    assert got["robot_faults"] == 0
    if case.scenario.startswith("arm"):
        assert got["violations"] is None and got["min_separation_m"] is None  # the tag is on the robot
    else:
        assert got["violations"] == 0 == ref["violations"]
    found = differences(got, ref, float_tolerance(case))
    same_build = libraries() == STORED["libraries"]
    assert not found, (f"{case.id} differs from its baseline ("
                       + ("same library versions" if same_build else
                          f"libraries {libraries()} vs the baseline's {STORED['libraries']}") + "):\n  "
                       + "\n  ".join(found))


def test_the_comparison_is_exact_where_it_should_be():
    ref = {"stops": 2, "method": "wls", "task_time_ratio": 1.25, "stops_by_reason": {"ssm_stop": 1},
           "min_margin_m": None}
    assert differences(dict(ref), ref, 1e-9) == []
    assert differences({**ref, "task_time_ratio": 1.25 * (1 + 5e-10)}, ref, 1e-9) == []
    assert differences({**ref, "task_time_ratio": 1.25 * (1 + 2e-9)}, ref, 1e-9) == [
        "task_time_ratio: 1.2500000025 != baseline 1.25 (relative 2.00e-09, allowed 1e-09)"]
    assert differences({**ref, "task_time_ratio": 1.25 * (1 + 2e-9)}, ref, 1e-5) == []  # a learned stage
    assert differences({**ref, "stops": 3}, ref, 1e-5) == ["stops: 3 != baseline 2"]  # counts: always exact
    assert differences({**ref, "stops": 2.0}, ref, 1e-5) == ["stops: 2.0 != baseline 2"]
    assert differences({**ref, "stops_by_reason": {"ssm_stop": 1, "hand_lost": 1}}, ref, 1e-9) == [
        "stops_by_reason: keys ['hand_lost', 'ssm_stop'] != baseline ['ssm_stop']"]
    assert differences({**ref, "min_margin_m": 0.1}, ref, 1e-9) == ["min_margin_m: 0.1 != baseline None"]
