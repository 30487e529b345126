"""Unit tests of the integrity checks on synthetic ticks: clean data passes unchanged, each fault gets the
right status, a reason and an inflated covariance."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from firmware_io.records import BaroSample, ImuSample
from hrc_localizer.estimate import LOST_VARIANCE_M2, Estimate, Status
from hrc_localizer.frontend import RangeObs, TickInputs
from hrc_localizer.height import HeightEstimate, RawHeight, height_to_pressure_pa
from hrc_localizer.integrity import IntegrityMonitor, IntegrityParams, worsened
from hrc_localizer.integrity.anchor_map import AnchorMapCheck
from hrc_localizer.integrity.innovation import RangeInnovation, short_side_bound
from hrc_localizer.integrity.params import BaroParams
from hrc_localizer.integrity.plausibility import BaroPlausibility, FiniteEstimate, ImuPlausibility, RangeRejects
from hrc_localizer.integrity.report import CheckResult, IntegrityReport
from hrc_localizer.integrity.stuck import StuckBaro, StuckImu, StuckRanges, log10_run_probability
from hrc_localizer.integrity.volume import CellVolume, VolumeCheck
from tests.hrc_localizer import synth as S

TICK_NS = 50_000_000
SD_M = 0.10
CELL = S.make_cell(S.PAPER_ANCHORS, range_sd_m=SD_M)
MIXED = S.make_cell(S.MIXED_ANCHORS, range_sd_m=SD_M)
# no symmetry maps this layout onto itself (MIXED is nearly a square: A <-> C is nearly a mirror image there)
IRREGULAR_ANCHORS = {"A": (-2.5, -2.0, 0.3), "B": (3.0, -2.5, 2.4), "C": (2.0, 3.0, 0.8), "D": (-3.2, 1.2, 2.6)}
IRREGULAR = S.make_cell(IRREGULAR_ANCHORS, range_sd_m=SD_M)
HAND = np.array([0.4, -0.7, 1.0])
COV = np.eye(3) * 0.05 ** 2


def estimate(t_ns: int, p=HAND, cov=COV, status=Status.OK) -> Estimate:
    return Estimate(t_ns, np.asarray(p, float), cov, status, "test")


def ranges(t_ns: int, cell=CELL, p=HAND, rng=None, sd=SD_M, bias=None) -> tuple[RangeObs, ...]:
    bias = bias or {}
    out = []
    for a in cell.anchors:
        r = float(np.linalg.norm(np.asarray(a.position_m) - p)) + bias.get(a.id, 0.0)
        if rng is not None:
            r += float(rng.normal(0.0, sd))
        out.append(RangeObs(t_ns, a.id, r, sd))
    return tuple(out)


def imu(t_ns: int, rng, acc=None) -> ImuSample:
    a = acc if acc is not None else tuple(float(x) for x in np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.1, 3))
    return ImuSample(t_ns, a, tuple(float(x) for x in rng.normal(0, 0.01, 3)), (1.0, 0.0, 0.0, 0.0))


def tick(t_ns: int, new_ranges=(), imu_samples=(), heights=(), rejected=0, z_m=None) -> TickInputs:
    height = None if z_m is None else HeightEstimate(t_ns, z_m, 0.05 ** 2, 0.0, "dual")
    return TickInputs(t_ns=t_ns, new_ranges=tuple(new_ranges), latest={o.anchor_id: o for o in new_ranges},
                      height=height, new_heights=tuple(heights), new_imu=tuple(imu_samples), rejected_ranges=rejected)


def run_ranges(check, n_ticks: int, ranges_at, seed: int = 0) -> list[CheckResult]:
    """`check` over ticks 1..n_ticks whose ranges are `ranges_at(k, t_ns, rng)`, the estimate at HAND."""
    rng = np.random.default_rng(seed)
    return [check.step(tick(k * TICK_NS, ranges_at(k, k * TICK_NS, rng)), estimate(k * TICK_NS), None)
            for k in range(1, n_ticks + 1)]


def clean_stream(n_ticks: int, seed: int = 0, cell=CELL):
    """(inputs, estimate, baro records) of a tag at rest with noisy ranges, IMU and barometers."""
    rng = np.random.default_rng(seed)
    for k in range(1, n_ticks + 1):
        t = k * TICK_NS
        baro = [BaroSample(t, loc, round(height_to_pressure_pa(z) + rng.normal(0, 1.2)))
                for loc, z in (("tag", HAND[2]), ("base", 1.914))]
        heights = (RawHeight(t, HAND[2] + float(rng.normal(0, 0.1)), 0.1),)
        yield tick(t, ranges(t, cell, rng=rng), [imu(t, rng)], heights, z_m=HAND[2]), estimate(t), baro


# --- the monitor ------------------------------------------------------------------------------------------

def test_clean_data_passes_through_as_the_same_object():
    mon = IntegrityMonitor(CELL)
    for inputs, est, baro in clean_stream(200):
        for r in baro:
            mon.observe(r)
        out, report = mon.check(inputs, est)
        assert out is est
        assert report.status is Status.OK, report.reason
    # every check judged something by the end (no check silently idle on clean data)
    assert all(math.isfinite(c.value) for c in report.checks), [c.name for c in report.checks if not math.isfinite(c.value)]


def test_monitor_is_deterministic():
    def reports():
        mon = IntegrityMonitor(CELL)
        out = []
        for k, (inputs, est, baro) in enumerate(clean_stream(60, seed=3)):
            if k > 40:  # frozen ranges from here on
                inputs = tick(inputs.t_ns, [RangeObs(inputs.t_ns, o.anchor_id, 1.0 + i, SD_M) for i, o in enumerate(inputs.new_ranges)])
            for r in baro:
                mon.observe(r)
            out.append(mon.check(inputs, est)[1])
        return out
    a, b = reports(), reports()
    assert [[(c.status, c.value, c.reason) for c in r.checks] for r in a] == \
           [[(c.status, c.value, c.reason) for c in r.checks] for r in b]
    assert a[-1].status is Status.LOST


def test_worsened_degraded_scales_and_adds_variance():
    est = estimate(0, cov=np.diag([0.01, 0.02, 0.03]))
    report = IntegrityReport(0, (CheckResult("x", Status.DEGRADED, 2.0, 1.0, "-", "x failed", cov_scale=3.0),
                                 CheckResult("y", Status.DEGRADED, 2.0, 1.0, "-", "y failed", var_add_m2=0.5)))
    out = worsened(est, report, IntegrityParams())
    np.testing.assert_allclose(out.cov_m2, np.diag([0.03, 0.06, 0.09]) + 0.5 * np.eye(3))
    assert out.status is Status.DEGRADED and out.reason == "integrity: x failed; y failed"
    np.testing.assert_array_equal(out.p_m, est.p_m)


def test_worsened_lost_adds_the_anywhere_variance_and_keeps_the_estimators_reason():
    est = Estimate(0, HAND, COV, Status.DEGRADED, "test", "3 anchors")
    out = worsened(est, IntegrityReport(0, (CheckResult("x", Status.LOST, 1.0, 0.0, "-", "bad"),)), IntegrityParams())
    assert out.status is Status.LOST and out.reason == "3 anchors; integrity: bad"
    np.testing.assert_allclose(out.cov_m2, COV + np.eye(3) * LOST_VARIANCE_M2)


class _Widening:
    """A check that always passes asking for `z_var_add_m2` (the way `height_fit` widens z)."""

    name = "widening"

    def __init__(self, z_var_add_m2: float) -> None:
        self.z = z_var_add_m2

    def observe(self, record) -> None:
        pass

    def step(self, inputs, estimate, previous) -> CheckResult:
        return CheckResult(self.name, Status.OK, 0.4, 0.75, "m", "z widened", z_var_add_m2=self.z)


def test_a_passing_check_widens_z_alone_and_the_status_stays_ok():
    inputs, est, _ = next(iter(clean_stream(1)))
    mon = IntegrityMonitor(CELL)
    mon.checks = (_Widening(0.07),)
    out, report = mon.check(inputs, est)
    assert out.status is Status.OK and out.reason == "" and report.status is Status.OK
    expected = np.array(est.cov_m2, dtype=float)
    expected[2, 2] += 0.07
    np.testing.assert_array_equal(out.cov_m2, expected)
    np.testing.assert_array_equal(out.p_m, est.p_m)
    # with a failing check too, the widening comes on top of the degraded inflation
    failing = CheckResult("x", Status.DEGRADED, 2.0, 1.0, "-", "x failed", var_add_m2=0.5)
    worse = worsened(est, IntegrityReport(0, (failing, report.checks[0])), IntegrityParams())
    np.testing.assert_allclose(np.diag(worse.cov_m2), np.diag(est.cov_m2) + 0.5 + np.array([0.0, 0.0, 0.07]))


def test_degraded_gets_at_least_the_degraded_sd():
    est = estimate(0)
    out = worsened(est, IntegrityReport(0, (CheckResult("x", Status.DEGRADED, 1.0, 0.0, "-", "bad"),)), IntegrityParams())
    assert np.all(np.diag(out.cov_m2) >= IntegrityParams().degraded_sd_add_m ** 2)


# --- volume ----------------------------------------------------------------------------------------------

def test_volume_default_is_the_anchor_hull_plus_margin():
    vol = CellVolume(CELL)
    assert vol.distance_outside_m(HAND) == 0.0
    assert vol.distance_outside_m([2.485 + 1.4, 0.0, 1.0]) == 0.0          # within the 1.5 m margin
    assert vol.distance_outside_m([0.0, 2.485 + 6.0, 1.0]) == pytest.approx(4.5)
    assert vol.distance_outside_m([0.0, 0.0, 1.914 + 2.5 + 1.0]) == pytest.approx(1.0)


def test_volume_box_given():
    vol = CellVolume(CELL, box_m=((-3.5, -2.5, 0.0), (3.5, 2.5, 2.6)))
    assert vol.distance_outside_m([0.0, 2.5 + 4.5, 1.0]) == pytest.approx(4.5)
    assert vol.distance_outside_m([0.0, 0.0, -0.3]) == pytest.approx(0.3)
    with pytest.raises(ValueError):
        CellVolume(CELL, box_m=((0, 0, 0), (0, 1, 1)))


def test_volume_check_flags_outside_as_lost_with_inflated_covariance():
    mon = IntegrityMonitor(CELL)
    far = estimate(TICK_NS, p=(0.0, 2.485 + 6.0, 1.0))
    out, report = mon.check(tick(TICK_NS), far)
    assert out.status is Status.LOST and "4.50 m outside the anchors' hull" in out.reason
    assert np.all(np.linalg.eigvalsh(out.cov_m2) >= LOST_VARIANCE_M2)


def test_monitor_takes_the_cells_room_as_its_volume():
    from dataclasses import replace

    from hrc_localizer.cell import RoomBox
    roomed = replace(CELL, room=RoomBox((-3.5, -2.5, 0.0), (3.5, 2.5, 2.6)))
    below_floor = estimate(TICK_NS, p=(0.0, 0.0, -0.5))
    out, _ = IntegrityMonitor(roomed).check(tick(TICK_NS), below_floor)
    assert out.status is Status.LOST and "0.50 m outside the cell's room" in out.reason
    assert IntegrityMonitor(CELL).check(tick(TICK_NS), below_floor)[0] is below_floor  # the hull's volume reaches lower


def test_volume_check_allows_an_uncertain_estimate_near_the_edge():
    check = VolumeCheck(CellVolume(CELL))
    near = estimate(0, p=(0.0, 2.485 + 1.5 + 0.5, 1.0), cov=np.eye(3) * 0.25 ** 2)  # 0.5 m out, sd 0.25 m
    assert not check.step(tick(0), near, None).failed
    sure = estimate(0, p=(0.0, 2.485 + 1.5 + 0.5, 1.0), cov=np.eye(3) * 0.05 ** 2)
    assert check.step(tick(0), sure, None).status is Status.LOST


# --- stuck values ----------------------------------------------------------------------------------------

def test_run_probability_bounds_a_simulated_quantised_noise():
    """P(two identical readings) of N(0, sigma) quantised at q is at most the bound (here: 1 cm, 5 cm)."""
    rng = np.random.default_rng(1)
    x = np.round(rng.normal(0.3, 0.05, 200_000) / 0.01)
    observed = np.mean(x[1:] == x[:-1])
    bound = 10 ** log10_run_probability(2, math.log10(0.01 / (math.sqrt(2 * math.pi) * 0.05))) * math.sqrt(2)
    assert observed <= bound
    assert observed > 0.5 * bound  # and it is tight (the exact value is q / (2 sqrt(pi) sigma))


def test_frozen_ranges_of_every_anchor_are_lost_after_two_repeats():
    check = StuckRanges(CELL)
    rng = np.random.default_rng(0)
    frozen = ranges(0, rng=rng)
    results = []
    for k in range(1, 6):
        t = k * TICK_NS
        results.append(check.step(tick(t, [RangeObs(t, o.anchor_id, o.range_m, o.sd_m) for o in frozen]), estimate(t), None))
    assert [r.status for r in results] == [Status.OK, Status.OK, Status.LOST, Status.LOST, Status.LOST]
    assert "A x3, B x3, C x3, D x3" in results[2].reason
    assert results[3].var_add_m2 == pytest.approx((2.0 * 3 * TICK_NS * 1e-9) ** 2)


def test_one_frozen_anchor_is_degraded_after_its_noise_allows():
    def a_frozen(k, t, rng):
        return [RangeObs(t, "A", 3.0, SD_M)] + [o for o in ranges(t, rng=rng) if o.anchor_id != "A"]
    statuses = [r.status for r in run_ranges(StuckRanges(CELL), 15, a_frozen)]
    # (q / sqrt(2 pi) 5 cm)^(k-1) / sqrt(k) < 1e-9 first at k = 9 identical reports
    assert statuses.index(Status.DEGRADED) == 8
    assert set(statuses[8:]) == {Status.DEGRADED}


def test_frozen_imu_is_degraded_and_a_noisy_one_is_not():
    check = StuckImu()
    rng = np.random.default_rng(0)
    noisy = [check.step(tick(k * TICK_NS, imu_samples=[imu(k * TICK_NS, rng)]), estimate(k * TICK_NS), None) for k in range(1, 50)]
    assert not any(r.failed for r in noisy)
    frozen_acc = (0.1, 0.2, 9.8)
    frozen = [check.step(tick(t, imu_samples=[imu(t, rng, frozen_acc)]), estimate(t), None)
              for t in (k * TICK_NS for k in range(50, 56))]
    # 2.5 decades a repeat: 5 identical samples are below 1e-9
    assert [r.status for r in frozen][:4] == [Status.OK] * 4
    assert frozen[4].status is Status.DEGRADED and "IMU frozen (5 identical samples" in frozen[4].reason


def test_frozen_barometer_is_seen_through_observe():
    check = StuckBaro()
    for k in range(1, 30):
        check.observe(BaroSample(k * TICK_NS, "base", 100900.0))
    r = check.step(tick(30 * TICK_NS), estimate(30 * TICK_NS), None)
    assert r.status is Status.DEGRADED and "base barometer frozen" in r.reason


# --- impossible values ---------------------------------------------------------------------------------

def test_impossible_ranges_in_a_row_are_lost():
    check = RangeRejects()
    rng = np.random.default_rng(0)
    assert not check.step(tick(TICK_NS, ranges(TICK_NS, rng=rng), rejected=1), estimate(TICK_NS), None).failed
    r = check.step(tick(2 * TICK_NS, rejected=4), estimate(2 * TICK_NS), None)
    # the tick before had an impossible one among accepted ones: the order is unknown, so it counts
    assert r.status is Status.LOST and "the last 5 ranges impossible" in r.reason


def test_occasional_impossible_ranges_pass():
    check = RangeRejects()
    rng = np.random.default_rng(0)
    for k in range(1, 100):
        r = check.step(tick(k * TICK_NS, ranges(k * TICK_NS, rng=rng)[:3], rejected=1), estimate(k * TICK_NS), None)
        assert not r.failed


@pytest.mark.parametrize("acc, gyro, quat, words", [
    ((1e4, 1e4, 1e4), (0.0, 0.0, 0.0), None, "beyond the sensor"),
    ((0.0, 0.0, 9.8), (50.0, 0.0, 0.0), None, "angular rate"),
    ((0.0, 0.0, 9.8), (0.0, 0.0, 0.0), (1.2, 0.0, 0.0, 0.0), "quaternion"),
    ((math.nan, 0.0, 9.8), (0.0, 0.0, 0.0), None, "not finite"),
])
def test_impossible_imu_samples_are_degraded(acc, gyro, quat, words):
    check = ImuPlausibility()
    r = check.step(tick(TICK_NS, imu_samples=[ImuSample(TICK_NS, acc, gyro, quat)]), estimate(TICK_NS), None)
    assert r.status is Status.DEGRADED and words in r.reason
    # the newest sample's verdict stands until the next sample
    assert check.step(tick(2 * TICK_NS), estimate(2 * TICK_NS), None).failed


def test_sustained_6g_is_no_hand_but_a_6g_spike_is():
    six_g = (0.0, 0.0, 6 * 9.81)
    spike = ImuPlausibility()
    samples = [ImuSample(k * 5_000_000, six_g if k == 5 else (0.0, 0.0, 9.81)) for k in range(40)]
    assert not spike.step(tick(200_000_000, imu_samples=samples), estimate(200_000_000), None).failed
    sustained = ImuPlausibility()
    samples = [ImuSample(k * 5_000_000, six_g) for k in range(40)]
    r = sustained.step(tick(200_000_000, imu_samples=samples), estimate(200_000_000), None)
    assert r.status is Status.DEGRADED and "no hand sustains" in r.reason


def test_barometer_out_of_range_and_jump_and_impossible_height():
    vol = CellVolume(CELL)
    check = BaroPlausibility(vol.z_range_m)
    check.observe(BaroSample(0, "tag", 1e9))
    r = check.step(tick(TICK_NS), estimate(TICK_NS), None)
    assert r.status is Status.DEGRADED and "outside 50000-110000" in r.reason
    check = BaroPlausibility(vol.z_range_m)
    check.observe(BaroSample(0, "tag", height_to_pressure_pa(1.0)))
    check.observe(BaroSample(TICK_NS, "tag", height_to_pressure_pa(84.0)))
    r = check.step(tick(TICK_NS), estimate(TICK_NS), None)
    assert r.status is Status.DEGRADED and "jumped +83.00 m" in r.reason
    held_ticks = int(BaroParams().jump_hold_s / (TICK_NS * 1e-9))
    assert check.step(tick(held_ticks * TICK_NS), estimate(held_ticks * TICK_NS), None).failed   # held ...
    assert not check.step(tick((held_ticks + 2) * TICK_NS), estimate((held_ticks + 2) * TICK_NS), None).failed
    check = BaroPlausibility(vol.z_range_m)
    r = check.step(tick(TICK_NS, heights=[RawHeight(TICK_NS, 84.0, 0.1)]), estimate(TICK_NS), None)
    assert r.status is Status.DEGRADED and "tag height 84.00 m outside" in r.reason
    assert check.step(tick(2 * TICK_NS), estimate(2 * TICK_NS), None).failed  # until the next height


def test_a_moving_tag_barometer_is_no_jump():
    check = BaroPlausibility(CellVolume(CELL).z_range_m)
    for k in range(20):  # 1.5 m/s up, sampled at 20 Hz
        check.observe(BaroSample(k * TICK_NS, "tag", height_to_pressure_pa(0.2 + 1.5 * k * 0.05)))
    assert not check.step(tick(20 * TICK_NS), estimate(20 * TICK_NS), None).failed


def test_non_finite_estimate_is_lost_unless_already_lost():
    check = FiniteEstimate()
    r = check.step(tick(0), estimate(0, p=(math.nan, 0.0, 1.0)), None)
    assert r.status is Status.LOST and "not finite" in r.reason
    assert not check.step(tick(0), Estimate.lost(0, "test", "initialising"), None).failed
    bad_cov = estimate(0, cov=np.diag([0.01, -0.5, 0.01]))
    assert check.step(tick(0), bad_cov, None).status is Status.LOST


# --- innovation ------------------------------------------------------------------------------------------

def test_short_side_bound_matches_monte_carlo():
    rng = np.random.default_rng(2)
    n, alpha = 20, 0.01
    sums = np.sum(np.minimum(rng.standard_normal((100_000, n)), 0.0) ** 2, axis=1)
    assert np.mean(sums > short_side_bound(n, alpha)) == pytest.approx(alpha, rel=0.15)


def _innovation_run(check, n_ticks, p_est, bias=None, seed=0):
    rng = np.random.default_rng(seed)
    prev, results = None, []
    for k in range(1, n_ticks + 1):
        t = k * TICK_NS
        est = estimate(t, p=p_est)
        results.append(check.step(tick(t, ranges(t, rng=rng, bias=bias)), est, prev))
        prev = est
    return results


def test_innovation_passes_consistent_ranges_and_nlos():
    check = RangeInnovation(CELL)
    assert not any(r.failed for r in _innovation_run(check, 100, HAND))
    nlos = RangeInnovation(CELL)  # one anchor 1 m long (NLOS) the whole time: no evidence against the estimate
    assert not any(r.failed for r in _innovation_run(nlos, 100, HAND, bias={"A": 1.0}))


def test_innovation_bounds_are_worked_out_when_the_check_is_built(monkeypatch):
    # in the loop a new window size would import scipy (0.5 s, at the first check) or find a root (0.3 ms)
    from scipy import optimize

    from hrc_localizer.integrity.innovation import PRECOMPUTED_WINDOW_RANGES
    short_side_bound.cache_clear()
    params = RangeInnovation(CELL).p

    def no_root_in_the_loop(*args, **kwargs):
        raise AssertionError("a window bound was computed after the check was built")
    monkeypatch.setattr(optimize, "brentq", no_root_in_the_loop)
    assert all(short_side_bound(n, params.alpha) > 0.0
               for n in range(params.min_ranges, PRECOMPUTED_WINDOW_RANGES + 1))
    assert not any(r.failed for r in _innovation_run(RangeInnovation(CELL), 40, HAND))


def test_innovation_one_gross_short_outlier_is_not_a_fault():
    def one_outlier(k, t, rng):
        obs = list(ranges(t, rng=rng))
        if k == 30:
            obs[0] = RangeObs(t, obs[0].anchor_id, obs[0].range_m - 2.2, SD_M)
        return obs
    assert not any(r.failed for r in run_ranges(RangeInnovation(CELL), 59, one_outlier))


def test_innovation_flags_an_estimate_away_from_its_ranges():
    off = HAND + np.array([0.4, 0.0, 0.0])   # 0.4 m off, claiming 5 cm
    results = _innovation_run(RangeInnovation(CELL), 40, off)
    first = next(r for r in results if r.failed)
    assert first.status in (Status.DEGRADED, Status.LOST) and first.cov_scale > 1.0
    far = HAND + np.array([2.0, 1.0, 0.0])   # metres off: gross
    assert _innovation_run(RangeInnovation(CELL), 40, far)[-1].status is Status.LOST


def test_innovation_flags_every_range_long_at_once():
    """Ranges of a tag 4 m away, all longer than predicted: not NLOS, degraded within the reaction time."""
    results = _innovation_run(RangeInnovation(CELL), 25, HAND, bias={a: 3.0 for a in "ABCD"})
    failed = [k for k, r in enumerate(results) if r.failed]
    assert failed and failed[0] <= 8 + 1  # as soon as the window holds min_ranges
    assert "longer than the estimate predicts" in results[failed[0]].reason


# --- anchor map ------------------------------------------------------------------------------------------

def moving_hand(t_ns: int) -> np.ndarray:
    """A hand circling at 0.5 m radius, 0.5 Hz (1.6 m/s): one position may fit a swap, a path does not."""
    w = 2 * math.pi * 0.5 * t_ns * 1e-9
    return HAND + 0.5 * np.array([math.cos(w), math.sin(w), 0.0])


def _map_run(cell, swap=None, n_ticks=40, seed=0):
    check = AnchorMapCheck(cell)
    rng = np.random.default_rng(seed)
    results = []
    for k in range(1, n_ticks + 1):
        t = k * TICK_NS
        obs = ranges(t, cell, p=moving_hand(t), rng=rng)
        if swap:
            names = {swap[0]: swap[1], swap[1]: swap[0]}
            obs = tuple(RangeObs(o.t_ns, names.get(o.anchor_id, o.anchor_id), o.range_m, o.sd_m) for o in obs)
        results.append(check.step(tick(t, obs, z_m=HAND[2]), estimate(t, p=moving_hand(t)), None))
    return results


def test_anchor_map_consistent_passes():
    assert not any(r.failed for r in _map_run(IRREGULAR))
    assert not any(r.failed for r in _map_run(MIXED))


@pytest.mark.parametrize("swap", list(itertools.combinations("ABCD", 2)))
def test_anchor_map_swap_named_in_an_asymmetric_cell(swap):
    results = _map_run(IRREGULAR, swap)
    first = next(k for k, r in enumerate(results) if r.failed)
    assert (first + 1) * TICK_NS * 1e-9 <= 2.0
    assert results[-1].status is Status.LOST and f"{swap[0]} <-> {swap[1]}" in results[-1].reason


def test_anchor_map_detection_is_held():
    check = AnchorMapCheck(IRREGULAR)
    rng = np.random.default_rng(0)

    def step(k: int, swap: dict) -> CheckResult:
        t = k * TICK_NS
        obs = tuple(RangeObs(o.t_ns, swap.get(o.anchor_id, o.anchor_id), o.range_m, o.sd_m)
                    for o in ranges(t, IRREGULAR, p=moving_hand(t), rng=rng))
        return check.step(tick(t, obs, z_m=HAND[2]), estimate(t, p=moving_hand(t)), None)

    results = {k: step(k, {"A": "D", "D": "A"}) for k in range(1, 41)}
    results.update({k: step(k, {}) for k in range(41, 41 + 200)})   # rewired at tick 41
    last_detection = max(k for k, r in results.items() if r.failed and "held" not in r.reason)
    hold_ticks = int(AnchorMapCheck(IRREGULAR).p.hold_s / (TICK_NS * 1e-9))
    assert 41 <= last_detection <= 41 + 20                                  # until the 1 s window is clean
    assert results[last_detection + 1].status is Status.LOST and "held" in results[last_detection + 1].reason
    assert results[last_detection + hold_ticks - 1].failed
    assert not results[last_detection + hold_ticks + 1].failed


def test_anchor_map_square_diagonal_swap_is_a_mirror_image():
    """The documented limit: in the paper's square, A <-> C fits the mirrored position as well as the truth."""
    assert not any(r.failed for r in _map_run(CELL, ("A", "C")))


# --- the offline pipeline ------------------------------------------------------------------------------

def test_localize_shows_every_record_to_the_monitor():
    """A frozen base barometer is visible only in the raw records: `localize(..., monitor=...)` passes them."""
    from hrc_localizer import faults as F
    from hrc_localizer.methods import make_estimator
    from hrc_localizer.pipeline import localize

    cell = S.make_cell(S.PAPER_ANCHORS)
    recs = S.sensor_records(S.generate(S.PAPER_ANCHORS, S.static(HAND), S.SynthConfig(duration_s=6.0, range_sd_m=0.05,
                                                                                        baro_sd_pa=1.2, imu_acc_sd_mps2=0.1)))
    clean = localize(recs, cell, make_estimator("wls", cell), monitor=IntegrityMonitor(cell))
    assert not any("integrity" in e.reason for e in clean)
    frozen = localize(F.inject(recs, F.FrozenBaro("base"), 3.0), cell, make_estimator("wls", cell), monitor=IntegrityMonitor(cell))
    assert any("base barometer frozen" in e.reason for e in frozen)


def test_batched_fit_matches_wls_gauss_newton():
    from hrc_localizer.estimators.wls import gauss_newton, start_point
    from hrc_localizer.integrity.anchor_map import batched_fit

    rng = np.random.default_rng(4)
    anchors = np.array([a.position_m for a in IRREGULAR.anchors])
    hyps = np.array([anchors, anchors[[2, 1, 0, 3]], anchors[[0, 3, 2, 1]]])
    ranges = np.linalg.norm(anchors - HAND, axis=1) + rng.normal(0, 0.05, 4)
    sd = np.full(4, 0.1)
    for z in (HAND[2], None):
        starts = np.array([start_point(h, ranges, z) for h in hyps])
        fixes, residuals = batched_fit(hyps, np.tile(ranges, (3, 1)), sd, starts, z)
        for h, s0, fix, res in zip(hyps, starts, fixes, residuals):
            one = gauss_newton(h, ranges, sd, s0, z_fixed_m=z)
            np.testing.assert_allclose(fix, one.p_m, atol=1e-6)
            np.testing.assert_allclose(res, one.residuals_m, atol=1e-6)


# --- barometric height against the IMU --------------------------------------------------------------------

def _bobbing(n_ticks: int, height_sign_at, moving_at=lambda t: True, seed: int = 0, amplitude_m: float = 0.15,
             period_s: float = 4.0):
    """baro_motion over ticks of a hand bobbing vertically while `moving_at(t_s)` (IMU at 100 Hz with noise,
    raw heights at 20 Hz with 0.1 m noise) whose barometric height moves with sign `height_sign_at(t_s)`
    (-1: against the hand)."""
    from hrc_localizer.integrity.baro_motion import BaroMotion
    check, rng, w = BaroMotion(), np.random.default_rng(seed), 2.0 * math.pi / period_s

    def hand_z(t_s):  # vertical offset (m) and acceleration (m/s^2)
        a = amplitude_m if moving_at(t_s) else 0.0
        return a * math.sin(w * t_s), -a * w * w * math.sin(w * t_s)

    out = []
    for k in range(1, n_ticks + 1):
        t_ns = k * TICK_NS
        samples = [imu(t, rng, acc=(0.0, 0.0, 9.80665 + hand_z(t * 1e-9)[1] + float(rng.normal(0, 0.02))))
                   for t in range(t_ns - TICK_NS + 10_000_000, t_ns + 1, 10_000_000)]
        z = 1.0 + height_sign_at(t_ns * 1e-9) * hand_z(t_ns * 1e-9)[0] + float(rng.normal(0, 0.1))
        out.append(check.step(tick(t_ns, imu_samples=samples, heights=[RawHeight(t_ns, z, 0.1)]), estimate(t_ns), None))
    return out


def _at(results, t_s):
    return results[int(round(t_s / (TICK_NS * 1e-9))) - 1]


def test_a_barometric_height_that_moves_with_the_hand_passes():
    results = _bobbing(1200, lambda t: 1.0)  # 60 s
    assert not any(r.failed for r in results)
    assert results[-1].value > 0.5  # judged: the height's gain on the IMU's motion


def test_a_height_moving_against_the_hand_is_lost_after_the_window_and_held_until_it_moves_with_it():
    results = _bobbing(2400, lambda t: -1.0 if t < 60.0 else 1.0)  # swapped for 60 s, then wired right
    failed_s = [k * TICK_NS * 1e-9 for k, r in enumerate(results, 1) if r.failed]
    assert 26.0 <= failed_s[0] <= 30.0  # settle 6 s + window 20 s, then the first judgement
    assert _at(results, 59.9).status is Status.LOST and "barometers swapped" in _at(results, 59.9).reason
    assert 60.0 < failed_s[-1] < 90.0 and not results[-1].failed  # cleared by motion clearly with the hand


def test_a_still_hand_does_not_clear_a_detected_swap():
    results = _bobbing(2400, lambda t: -1.0, moving_at=lambda t: t < 40.0)  # swapped; still after 40 s
    assert _at(results, 39.0).failed and all(r.failed for r in results[int(40.0 / 0.05):])
