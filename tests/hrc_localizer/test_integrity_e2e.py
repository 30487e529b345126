"""End to end at the localizer level: simulated drill tasks and real logs -> front end -> robust-ekf ->
integrity monitor, with faults injected into the record stream at a known time.

Measured: the detection time (first tick whose status is not `ok` after the first faulty record) against a
stated budget, the ok ticks after detection while the fault lasts, and the false-alarm rate (ticks the
estimator called `ok` that the monitor did not) on clean runs. `pytest -s` prints every number.
"""
from __future__ import annotations

import functools
import itertools
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import scenarios
from firmware_io.records import TruthSample
from hrc_localizer import faults as F
from hrc_localizer.calibrate import calibrate
from hrc_localizer.cell import load_cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.methods import make_estimator
from hrc_localizer.frontend import Frontend
from hrc_localizer.integrity import IntegrityMonitor, IntegrityReport
from hrc_localizer.pipeline import ticks
from hrc_localizer.scenario_bridge import to_cell_spec
from hrc_localizer.sensor_log import read_sensor_log
from robot_bridge.ssm import SsmParams
from tests.hrc_localizer import synth as S
from tests.hrc_localizer.test_integrity import IRREGULAR_ANCHORS

T_R_S = 0.15           # the runtime's reaction time: the budget for gross faults
ANCHOR_MAP_S = 2.0     # the budget for a miswired anchor map
FAULT_S = 3.0             # faults last until the run ends this much after they start
MOVING_MPS = 0.4          # ... which is the first time after SETTLED_S that the hand moves this fast
SETTLED_S = 10.0          #     and the system says ok (task1 seed 1: 10.8 s, task2 seed 1: 13.2 s)
# seeds of the attack runs: 1 by default; HRC_INTEGRITY_SEEDS=1,2,3 for the worst case of docs/integrity.md
ATTACK_SEEDS = [int(s) for s in os.environ.get("HRC_INTEGRITY_SEEDS", "1").split(",")]
FALSE_ALARM_MAX = 1e-3  # of the ticks the estimator calls ok
DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
METHOD = "robust-ekf"


@dataclass(frozen=True, eq=False)
class Tick:
    raw: Estimate       # the estimator's
    out: Estimate       # after the monitor
    report: IntegrityReport


def monitored(cell, records) -> list[Tick]:
    estimator, monitor = make_estimator(METHOD, cell), IntegrityMonitor(cell)
    out = []
    for inputs in ticks(records, Frontend(cell), observe=monitor.observe):
        raw = estimator.step(inputs)
        checked, report = monitor.check(inputs, raw)
        out.append(Tick(raw, checked, report))
    return out


# A layout without symmetry (the paper's square maps onto itself under the diagonal swaps A <-> C, B <-> D).
IRREGULAR_BASE_HEIGHT_M = 1.5


@functools.lru_cache(maxsize=None)
def simulated(task: str, seed: int, duration_s: float | None = None, irregular: bool = False):
    base = (S.make_cell(IRREGULAR_ANCHORS, base_height_m=IRREGULAR_BASE_HEIGHT_M, name="irregular") if irregular
            else load_cell(scenarios.default_cell_path()))
    overrides = {} if duration_s is None else {"duration_s": duration_s}
    run = scenarios.simulate(task, seed, to_cell_spec(base), **overrides)
    cell = base.with_offsets({a: (o, run.calibration_sd_m, run.range_sd_m) for a, o in run.calibrated_offsets_m.items()})
    return cell, tuple(run.records)


@functools.lru_cache(maxsize=None)
def clean_run(task: str, seed: int, duration_s: float | None = None) -> tuple[Tick, ...]:
    return tuple(monitored(*simulated(task, seed, duration_s)))


@functools.lru_cache(maxsize=None)
def attack_start_s(task: str, seed: int) -> float:
    """The first truth time after SETTLED_S with the hand faster than MOVING_MPS and the tick before ok."""
    _, records = simulated(task, seed)
    truth = [r for r in records if isinstance(r, TruthSample)]
    t_s = np.array([r.t_ns for r in truth]) * 1e-9
    speed = np.linalg.norm(np.gradient(np.array([r.p_m for r in truth]), t_s, axis=0), axis=1)
    run = clean_run(task, seed)
    for t in t_s[(t_s > SETTLED_S) & (speed > MOVING_MPS)]:
        if [k for k in run if k.out.t_ns < t * 1e9][-1].out.status is Status.OK:
            return float(t)
    raise AssertionError(f"{task} seed {seed}: the hand never moves while the system says ok")


def attack_records(task: str, seed: int, start_s: float):
    """The clean run's records up to FAULT_S after `start_s` (the estimates up to a time depend only on the
    records before it)."""
    cell, records = simulated(task, seed)
    return cell, tuple(r for r in records if r.t_ns <= (start_s + FAULT_S) * 1e9)


# --- attacks ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Attack:
    fault: object            # cell -> Fault
    budget_s: float
    status: Status           # the least severe status that counts as the right answer


PAPER_ROOM_WALL_Y_M, PAPER_ROOM_WALL_X_M = 2.5, 3.5
ATTACKS = {
    "ranges 1e9": Attack(lambda c: F.RangeValue(1e9), T_R_S, Status.LOST),
    "ranges negative": Attack(lambda c: F.RangeValue(-1.0), T_R_S, Status.LOST),
    "ranges 0": Attack(lambda c: F.RangeValue(0.0), T_R_S, Status.LOST),
    "ranges 62 m": Attack(lambda c: F.RangeValue(62.0), T_R_S, Status.LOST),
    "ranges NaN": Attack(lambda c: F.NanValues(["ranges"]), T_R_S, Status.LOST),
    "ranges frozen": Attack(lambda c: F.FrozenRanges(), T_R_S, Status.LOST),
    "ranges 4.5 m beyond the y wall": Attack(lambda c: F.RangesFromPoint(c, (0.0, PAPER_ROOM_WALL_Y_M + 4.5, 1.0)), T_R_S, Status.DEGRADED),
    "ranges 4.5 m beyond the x wall": Attack(lambda c: F.RangesFromPoint(c, (PAPER_ROOM_WALL_X_M + 4.5, 0.0, 1.0)), T_R_S, Status.DEGRADED),
    "anchors A and B swapped": Attack(lambda c: F.SwappedAnchors("A", "B"), ANCHOR_MAP_S, Status.LOST),
    "IMU 1e4 m/s^2": Attack(lambda c: F.ImuValue((1e4, 1e4, 1e4)), T_R_S, Status.DEGRADED),
    "IMU NaN": Attack(lambda c: F.NanValues(["imu"]), T_R_S, Status.DEGRADED),
    "tag barometer +83 m": Attack(lambda c: F.BaroStep(83.0, "tag"), T_R_S, Status.DEGRADED),
    "base barometer +83 m": Attack(lambda c: F.BaroStep(83.0, "base"), T_R_S, Status.DEGRADED),
    "barometers NaN": Attack(lambda c: F.NanValues(["baro"]), T_R_S, Status.DEGRADED),
    # not gross (the IMU only shapes the filter's process noise; a frozen barometer only ages the height):
    # the budget is what their noise needs to tell (5 and 19 identical samples at 20 Hz) plus a tick
    "IMU frozen": Attack(lambda c: F.FrozenImu(), 0.30, Status.DEGRADED),
    "tag barometer frozen": Attack(lambda c: F.FrozenBaro("tag"), 1.00, Status.DEGRADED),
}
_SEVERITY = {Status.OK: 0, Status.DEGRADED: 1, Status.LOST: 2}


@dataclass(frozen=True)
class Detection:
    delay_s: float           # inf: never
    status: Status           # the worst status within the budget after injection
    reason: str
    ok_after: int            # ok ticks after the first detection while the fault lasts
    estimator_delay_s: float  # when the estimator alone said so


def detect(run: list[Tick], t0_ns: int, budget_s: float) -> Detection:
    after = [k for k in run if k.out.t_ns >= t0_ns]
    first = next((k for k in after if k.out.status is not Status.OK), None)
    raw_first = next((k for k in after if k.raw.status is not Status.OK), None)
    if first is None:
        return Detection(math.inf, Status.OK, "", len(after), math.inf)
    within = [k for k in after if k.out.t_ns <= first.out.t_ns + budget_s * 1e9]
    worst = max((k.out.status for k in within), key=_SEVERITY.__getitem__)
    ok_after = sum(1 for k in after if k.out.t_ns > first.out.t_ns and k.out.status is Status.OK)
    return Detection((first.out.t_ns - t0_ns) * 1e-9, worst, first.out.reason, ok_after,
                     math.inf if raw_first is None else (raw_first.raw.t_ns - t0_ns) * 1e-9)


def first_faulty_ns(records, start_s: float) -> int:
    return min(r.t_ns for r in records if r.t_ns >= start_s * 1e9 and not isinstance(r, TruthSample))


@pytest.mark.parametrize("seed", ATTACK_SEEDS)
@pytest.mark.parametrize("task", ["task1", "task2"])
@pytest.mark.parametrize("name", list(ATTACKS))
def test_attack_detected_within_budget(name, task, seed):
    attack = ATTACKS[name]
    start_s = attack_start_s(task, seed)
    cell, records = attack_records(task, seed, start_s)
    attacked = F.inject(records, attack.fault(cell), start_s)
    d = detect(monitored(cell, attacked), first_faulty_ns(attacked, start_s), attack.budget_s)
    print(f"\n{task} seed {seed} (from {start_s:.2f} s) {name}: detected after {d.delay_s * 1e3:.0f} ms (budget {attack.budget_s * 1e3:.0f} ms; "
          f"estimator alone {d.estimator_delay_s * 1e3:.0f} ms), {d.status}, ok ticks after: {d.ok_after} | {d.reason}")
    assert d.delay_s <= attack.budget_s
    assert _SEVERITY[d.status] >= _SEVERITY[attack.status]
    assert d.ok_after == 0


def test_anchor_map_names_the_swap_within_2_s():
    start_s = attack_start_s("task2", 1)
    cell, records = attack_records("task2", 1, start_s)
    t0 = first_faulty_ns(records, start_s)
    run = monitored(cell, F.inject(records, F.SwappedAnchors("A", "B"), start_s))
    named = next(k for k in run if k.out.t_ns >= t0 and k.report.check("anchor_map").failed)
    print(f"\nanchor map: {(named.out.t_ns - t0) * 1e-9:.2f} s | {named.report.check('anchor_map').reason}")
    assert (named.out.t_ns - t0) * 1e-9 <= ANCHOR_MAP_S
    # in the paper's square A <-> B and C <-> D are mirror images of each other: both are named
    assert "A <-> B" in named.report.check("anchor_map").reason


def test_every_swap_detected_from_start_up_in_an_irregular_cell():
    """A cell miswired from the start, in a layout without symmetry: every pairwise swap, task1 and task2
    (6 s runs, seed 1): lost within 2 s, and the swap named right by then (the first judgement, after 0.4 s
    of fixes, can name another swap that fits those few fixes better)."""
    delays, named_right = {}, {}
    for task in ("task1", "task2"):
        cell, records = simulated(task, 1, 6.0, irregular=True)
        for swap in itertools.combinations(cell.anchor_ids, 2):
            run = monitored(cell, F.inject(records, F.SwappedAnchors(*swap), 0.0))
            first = next((k for k in run if k.report.check("anchor_map").failed), None)
            delays[task, swap] = math.inf if first is None else (first.out.t_ns - records[0].t_ns) * 1e-9
            at_budget = next(k for k in run if k.out.t_ns - records[0].t_ns >= ANCHOR_MAP_S * 1e9)
            named_right[task, swap] = f"{swap[0]} <-> {swap[1]}" in at_budget.report.check("anchor_map").reason
    print("\nirregular cell, anchor map lost after (s): " + ", ".join(f"{t} {a}<->{b} {d:.2f}" for (t, (a, b)), d in delays.items())
          + f"; named right at {ANCHOR_MAP_S:g} s: {sum(named_right.values())} of {len(delays)}")
    assert max(delays.values()) <= ANCHOR_MAP_S
    assert all(named_right.values()), [k for k, v in named_right.items() if not v]


BARO_MOTION_S = 30.0  # settle (6 s) + the window (20 s) + the vertical motion it needs


@pytest.mark.parametrize("seed", [1, 11])
def test_swapped_barometers_are_lost_once_the_hand_moves_vertically(seed):
    """Tag and base barometers exchanged from the start, task3 (the hand moves vertically): the fused height
    is the hand mirrored through the base barometer's 1.914 m, which the paper cell's coplanar anchors at
    that height cannot see. `baro_motion` calls it lost within BARO_MOTION_S and holds it to the end; the
    same runs clean never fail it (test_no_false_alarms_on_clean_simulated_tasks)."""
    cell, records = simulated("task3", seed)
    run = monitored(cell, F.inject(records, F.SwappedBaros(), 0.0))
    truth = [r for r in records if isinstance(r, TruthSample)]
    first = next((k for k in run if k.report.check("baro_motion").failed), None)
    assert first is not None, "swapped barometers never detected"
    delay_s = (first.out.t_ns - records[0].t_ns) * 1e-9
    after = [k for k in run if k.out.t_ns >= first.out.t_ns]
    before = [k for k in run[: run.index(first)] if k.raw.status is not Status.LOST]
    true_z = np.interp([k.out.t_ns for k in before], [r.t_ns for r in truth], [r.p_m[2] for r in truth])
    z_err = [abs(k.raw.p_m[2] - z) for k, z in zip(before, true_z)]
    print(f"\ntask3 seed {seed}, barometers swapped: lost after {delay_s:.1f} s (raw z error before it up to "
          f"{max(z_err, default=math.nan):.2f} m) | {first.report.check('baro_motion').reason}")
    assert delay_s <= BARO_MOTION_S
    assert all(k.out.status is Status.LOST for k in after)


def within_k_sd(judged: list[Tick], records, k: float = 3.0) -> tuple[float, float]:
    """Fractions of the `judged` ticks whose true error is within k sd on the largest axis of the covariance Z_d
    is sized from (`Estimate.bound_cov_m2`; Z_d itself is `Z_D_K` sd): of the estimator's own estimate and of
    the monitor's."""
    truth = [r for r in records if isinstance(r, TruthSample)]
    t = [k.out.t_ns for k in judged]
    true_p = np.array([np.interp(t, [r.t_ns for r in truth], [r.p_m[i] for r in truth]) for i in range(3)]).T

    def covered(estimates) -> float:
        return float(np.mean([np.linalg.norm(e.p_m - p) <= k * math.sqrt(max(np.linalg.eigvalsh(e.bound_cov_m2)[-1], 0.0))
                              for e, p in zip(estimates, true_p)]))

    return covered([k.raw for k in judged]), covered([k.out for k in judged])


HEIGHT_FIT_SETTLE_S = 4.0  # the check judges from 40 informative fixes in its 5 s window


@pytest.mark.parametrize("task", ["task2", "handover"])
def test_a_wrong_base_height_the_ranges_leave_long_is_degraded_and_covered(task):
    """`base_height_m` 0.8 m too high: the fused height is 0.8 m high, toward the paper cell's anchor plane,
    so every range is longer than the estimate predicts, which the estimators take for NLOS and the tag's
    range offset; without `height_fit` the estimate stays `ok` and its covariance holds almost none of the
    true error. With it, after the window fills, the estimate is degraded and the covariance (3 sd on its
    largest axis, tighter than Z_d's `Z_D_K`) holds the true error on at least 95 % of the ticks."""
    import dataclasses
    cell, records = simulated(task, 11, 20.0)
    wrong = dataclasses.replace(cell, barometer=dataclasses.replace(
        cell.barometer, base_height_m=cell.barometer.base_height_m + 0.8))
    run = monitored(wrong, records)
    judged = [k for k in run if k.out.t_ns >= records[0].t_ns + HEIGHT_FIT_SETTLE_S * 1e9]
    flagged = np.mean([k.report.check("height_fit").failed for k in judged])
    raw_cov, out_cov = within_k_sd(judged, records)
    print(f"\n{task} seed 11, base_height_m +0.8 m: height_fit failed on {flagged:.0%} of the ticks after "
          f"{HEIGHT_FIT_SETTLE_S:g} s; true error within 3 sd: {raw_cov:.0%} without the monitor, {out_cov:.0%} with it")
    assert raw_cov < 0.1  # the fault is real: the estimator alone is confidently wrong
    assert flagged >= 0.9 and out_cov >= 0.95
    assert clean_run(task, 11, 20.0) and not any(k.report.check("height_fit").failed for k in clean_run(task, 11, 20.0))


Z_D_K = SsmParams().z_d_k  # Z_d's radius in sd on the largest axis (4.03 at the monitor's 99.9 %)
DRIFT_MPS = 0.02   # a tag barometer climbing against the base (~14 Pa/min): 0.7 m in the 35 s after it starts
DRIFT_FROM_S = 5.0
DRIFT_JUDGED_FROM_S = 10.0


@pytest.mark.parametrize("task", ["task2", "handover"])
def test_a_tag_barometer_drifting_toward_the_anchor_plane_widens_z_before_the_limit(task):
    """The fused height climbs at 2 cm/s from 5 s: toward the paper cell's anchor plane, where the ranges it
    leaves long look like NLOS to the estimator (the direction only `height_fit` sees). Its disagreement
    reaches the 0.75 m limit only after ~25 s; before that the widening (d^2 - 0.3^2 on the z variance) must
    keep the true error within Z_d's radius (`Z_D_K` sd) on nearly every tick, where the estimator alone
    holds it on half. On the same world without the drift it widens nothing."""
    cell, records = simulated(task, 11, 40.0)
    run = monitored(cell, F.inject(records, F.BaroDrift(DRIFT_MPS), DRIFT_FROM_S))
    judged = [k for k in run if k.out.t_ns >= records[0].t_ns + DRIFT_JUDGED_FROM_S * 1e9]
    widened = np.mean([k.report.check("height_fit").z_var_add_m2 > 0.0 for k in judged])
    raw_cov, out_cov = within_k_sd(judged, records, Z_D_K)
    print(f"\n{task} seed 11, tag barometer +{DRIFT_MPS} m/s: z widened on {widened:.0%} of the ticks after "
          f"{DRIFT_JUDGED_FROM_S:g} s; true error within Z_d's {Z_D_K:.2f} sd: {raw_cov:.1%} without the monitor, "
          f"{out_cov:.1%} with it")
    # measured 25 Dec 2026: 47 % / 99.7-99.8 % (at 3 sd: 26-31 % / 88-91 %; before the acceleration input and
    # the protection covariance 47-56 % / 99.8 %, at 3 sd 34-37 % / 94 %)
    assert raw_cov < 0.6          # the estimator follows the drift, confident
    assert widened >= 0.3 and out_cov >= 0.99
    assert all(k.report.check("height_fit").z_var_add_m2 == 0.0 for k in clean_run(task, 11, 40.0))


# --- false alarms on clean data --------------------------------------------------------------------------

def false_alarms(run: list[Tick]) -> tuple[int, int, dict]:
    ok = [k for k in run if k.raw.status is Status.OK]
    alarms = [k for k in ok if k.out.status is not Status.OK]
    by_check: dict[str, int] = {}
    for k in alarms:
        for c in k.report.failed:
            by_check[c.name] = by_check.get(c.name, 0) + 1
    return len(alarms), len(ok), by_check


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("task", ["task1", "task2", "task3"])
def test_no_false_alarms_on_clean_simulated_tasks(task, seed):
    n, ok, by_check = false_alarms(clean_run(task, seed))
    print(f"\n{task} seed {seed}: {n} of {ok} ok ticks flagged ({n / ok:.3%}) {by_check}")
    assert n <= FALSE_ALARM_MAX * ok


def _real(log_dir: str, cell_name: str):
    path = DATA / log_dir
    if not (path / "log.csv").exists():
        pytest.skip(f"the shared dataset is not available at {path.resolve()}")
    cell = load_cell(path / cell_name)
    log = read_sensor_log(path / "log.csv", cell)
    cals = calibrate(log, cell)
    cell = cell.with_offsets({c.anchor_id: (c.offset_m, c.offset_sd_m, c.range_sd_m) for c in cals})
    return cell, list(log.sensor_records())


@pytest.mark.parametrize("log_dir, cell_name", [("util-twr-obs-log1", "cell-8.toml"), ("util-twr-obs-log1", "cell-low4.toml"),
                                                ("rcv-uwb/seq1", "cell.toml")])
def test_no_false_alarms_on_real_logs(log_dir, cell_name):
    cell, records = _real(log_dir, cell_name)
    n, ok, by_check = false_alarms(monitored(cell, records))
    print(f"\n{log_dir} {cell_name}: {n} of {ok} ok ticks flagged ({n / ok:.3%}) {by_check}")
    assert n <= FALSE_ALARM_MAX * ok
