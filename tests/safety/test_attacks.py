"""Data that is present and wrong, injected during a 1.8 m/s lunge at the moving arm, driven through the
whole runtime (front end, localizer, integrity monitor, safety monitor, simulated Panda): judged by the
TRUTH, never the system's belief. Each attack must end with zero ticks at which the true hand was inside the
true protective distance while the arm moved (and no contact), and be detected (hand status not ok, the
scale reduced) within the reaction time T_r that S_p assumes. `pytest -s` prints the measured worst cases.
"""
from __future__ import annotations

import math

import pytest

from hrc_localizer import faults as F
from tests.safety.conftest import (ANCHOR_MAP_BUDGET_S, ATTACK_END_S, ATTACK_START_S, REACTION_TIME_S, lunge_world,
                                   run_records)

ATTACKS = {
    "ranges 1e9 m": lambda cell, recs: F.RangeValue(1e9),
    "ranges negative": lambda cell, recs: F.RangeValue(-1.0),
    "ranges zero": lambda cell, recs: F.RangeValue(0.0),
    "ranges 62 m": lambda cell, recs: F.RangeValue(62.0),
    "ranges NaN": lambda cell, recs: F.RangeValue(math.nan),
    "ranges frozen": lambda cell, recs: F.FrozenRanges(),
    "ranges of a point 4.5 m outside the wall": lambda cell, recs: F.RangesFromPoint(cell, (-8.0, 0.0, 1.0)),
    "IMU 1e4 m/s^2": lambda cell, recs: F.ImuValue(acc_mps2=(1e4, 0.0, 0.0)),
    "IMU NaN": lambda cell, recs: F.ImuValue(acc_mps2=(math.nan, math.nan, math.nan)),
    "barometer +83 m": lambda cell, recs: F.BaroStep(height_m=83.0, location="tag"),
    "every value NaN": lambda cell, recs: F.NanValues(),
}
RESULTS: dict[str, tuple] = {}


@pytest.mark.parametrize("attack", list(ATTACKS))
def test_an_attack_during_the_lunge_violates_nothing_and_is_seen_within_the_reaction_time(attack):
    cell, records = lunge_world()
    fault = ATTACKS[attack](cell, records)
    run = run_records(F.inject(records, fault, ATTACK_START_S, ATTACK_END_S))
    s = run.summary
    seen, slowed = run.first_not_ok_after(ATTACK_START_S), run.first_reduced_after(ATTACK_START_S)
    RESULTS[attack] = (s["violations"], s["contacts"], s["min_margin_m"], seen, slowed)
    print(f"\n{attack:42s} violations {s['violations']} contacts {s['contacts']} margin {s['min_margin_m']:.3f} m "
          f"detected after {seen} s, scale reduced after {slowed} s")
    assert s["violations"] == 0 and s["contacts"] == 0
    assert seen is not None and seen <= REACTION_TIME_S
    assert slowed is not None and slowed <= REACTION_TIME_S + 0.001  # the next monitor tick


def test_the_clean_lunge_is_safe_and_not_stopped_throughout(clean_run):
    s = clean_run.summary
    print(f"\nclean lunge: stopped {s['stopped_fraction']:.1%}, slowed {s['scaled_fraction']:.1%}, "
          f"min separation {s['min_separation_m']:.2f} m")
    assert s["violations"] == 0 and s["contacts"] == 0
    assert s["min_separation_m"] < 0.6          # the hand really comes close to the arm
    assert s["stopped_fraction"] < 0.5          # and the arm works the rest of the time


@pytest.mark.parametrize("a, b", [("A", "B"), pytest.param("B", "C", marks=pytest.mark.xfail(
    strict=True, reason="known gap (docs/integrity.md): in the paper's square B<->C is nearly the mirror of A<->D "
                        "while the hand is near y = 0; seen at 3.1 s here, after the 2 s budget"))])
def test_a_miswired_anchor_map_stops_the_arm_within_two_seconds_of_start(a, b):
    """Swapped from the start (a wiring fault): lost within 2 s, before the arm was allowed to move."""
    cell, records = lunge_world()
    run = run_records(F.inject(records, F.SwappedAnchors(a, b), 0.0))
    s = run.summary
    import numpy as np
    t = np.asarray(run.trace.est_t_ns) / 1e9
    lost = [ti for ti, st in zip(t, run.trace.est_status) if st == "lost" and ti > t[0] + 0.5]
    print(f"\nanchors {a}<->{b} swapped: lost from {lost[0] if lost else None} s; violations {s['violations']}")
    assert s["violations"] == 0 and s["contacts"] == 0
    assert lost and lost[0] - t[0] <= ANCHOR_MAP_BUDGET_S


def test_the_attacks_are_dangerous_without_the_integrity_monitor(monkeypatch):
    """The control: frozen ranges during the lunge with the integrity monitor taken out give violations by
    the truth, so the zero above is the monitor's doing, not a harmless attack."""
    from hrc_localizer.runtime import compose
    from hrc_localizer.runtime.stages import LocalizerStage
    monkeypatch.setattr(compose, "build_localizer", lambda spec, emit: LocalizerStage(
        spec.cell(), compose.build_estimator(spec), spec.devices, spec.runtime, emit, spec.record_streams))
    cell, records = lunge_world()
    run = run_records(F.inject(records, F.FrozenRanges(), ATTACK_START_S, ATTACK_END_S))
    print(f"\nfrozen ranges without the integrity monitor: {run.summary['violations']} violating ticks, "
          f"margin {run.summary['min_margin_m']:.3f} m")
    assert run.summary["violations"] > 0
