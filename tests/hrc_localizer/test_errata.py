"""docs/errata.md items 1-5: every test shows that the PRINTED equation fails and the implemented one passes."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firmware_io.records import BaroSample, ImuSample
from hrc_localizer.estimate import Status
from hrc_localizer.estimators import sgl as sgl_module
from hrc_localizer.estimators.sgl import SglEstimator
from hrc_localizer.height import (BARO_EXPONENT, LAPSE_K_PER_M, P0_PA, T0_K, Ema, HeightFusion, HeightParams,
                                  VerticalSpeed, ema_weight, height_to_pressure_pa, pressure_to_height_m)
from tests.hrc_localizer import synth as S


# --- 1. barometric formula ------------------------------------------------------------------------------

def printed_eq1(p_pa: float, p0_pa: float = P0_PA) -> float:
    """Eq. (1) as typeset: (P0/P) instead of (P/P0)."""
    return T0_K / LAPSE_K_PER_M * (1.0 - (p0_pa / p_pa) ** BARO_EXPONENT)


@pytest.mark.parametrize("height_m", [0.5, 2.0, 10.0, 300.0])
def test_eq1_printed_gives_negative_height_implemented_positive(height_m):
    p = height_to_pressure_pa(height_m)
    assert p < P0_PA
    assert printed_eq1(p) < 0.0                       # the printed sign: negative height above the reference
    assert pressure_to_height_m(p) == pytest.approx(height_m, abs=1e-6)
    assert pressure_to_height_m(p) > 0.0


def test_eq1_exponent_value():
    # 0.190263 is the classic value (R = 8.31432); the constants of docs/errata.md item 1 (R = 8.3144598) give
    # 0.1902664. Both are the same formula to 2e-5 relative (< 1 mm over a 10 m height difference).
    assert BARO_EXPONENT == pytest.approx(0.190263, abs=1e-5)
    assert BARO_EXPONENT == pytest.approx(8.3144598 * 0.0065 / (9.80665 * 0.0289644), rel=1e-12)


def test_eq1_standard_atmosphere_1000m():
    assert pressure_to_height_m(89874.6) == pytest.approx(1000.0, abs=1.0)
    # 1 m is about 11.4 Pa at 1000 m
    assert height_to_pressure_pa(1000.0) == pytest.approx(89874.6, abs=11.0)
    assert abs(printed_eq1(89874.6) - 1000.0) > 100.0
    # near sea level about 0.083 m per Pa (docs/errata.md item 1)
    slope = pressure_to_height_m(P0_PA - 1.0) - pressure_to_height_m(P0_PA)
    assert slope == pytest.approx(0.083, abs=0.002)


# --- 2. dynamic EMA weight on descent ------------------------------------------------------------------

def _vertical_run(rule):
    """Tag oscillating vertically (0.5 m amplitude, 8 s period: up to 0.39 m/s), noise-free dual barometers at
    20 Hz and IMU at 100 Hz. `rule(vz, params) -> bool` says when the fast weight is used; None: the product's
    HeightFusion. Returns (t_s, estimated z, true z, true v_z) at every tag barometer sample after 4 s."""
    traj = S.Harmonic((0.0, 0.0, 1.0), (0.0, 0.0, 0.5), (1.0, 1.0, 8.0))
    recs = S.generate(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=24.0, truth_rate_hz=None))
    params = HeightParams()
    fusion = HeightFusion(S.PAPER_BASE_HEIGHT_M, None, params)
    # the printed rule: same v_z estimate, same EMAs, only the weight switch differs
    vz = VerticalSpeed(params)
    tag, base = Ema(), Ema()
    last_tag = None
    out = []
    for r in recs:
        if isinstance(r, ImuSample):
            fusion.on_imu(r)
            vz.on_imu(r)
        elif isinstance(r, BaroSample):
            fusion.on_baro(r)
            h = pressure_to_height_m(r.pressure_pa)
            if r.location == "base":
                base.update(h, ema_weight(params.w_base, 0.05, 0.05), 0.0)
                continue
            if base.value is not None:
                vz.on_baro_height(r.t_ns, h - base.value + S.PAPER_BASE_HEIGHT_M)
            dt = 0.05 if last_tag is None else (r.t_ns - last_tag) * 1e-9
            last_tag = r.t_ns
            fast = rule(vz.vz_mps, params) if rule is not None else None
            tag.update(h, ema_weight(params.w_fast if fast else params.w_slow, dt, 0.05), 0.0)
            t = r.t_ns * 1e-9
            if t < 4.0 or base.value is None:
                continue
            if rule is None:
                z = fusion.estimate(r.t_ns).z_m
            else:
                z = tag.value - base.value + S.PAPER_BASE_HEIGHT_M
            out.append((t, z, traj.position(t)[2], traj.velocity(t)[2]))
    return np.array(out)


def _lags(run):
    """Mean tracking error while clearly ascending and while clearly descending (|v_z| > 0.25 m/s)."""
    t, z, z_true, v = run.T
    up, down = v > 0.25, v < -0.25
    return float(np.mean(np.abs(z - z_true)[up])), float(np.mean(np.abs(z - z_true)[down]))


def printed_rule(vz: float, p: HeightParams) -> bool:
    return vz > 0.0          # eq. (2) as printed: fast weight only for v_z > 0


def test_eq2_descending_tag_uses_fast_weight_like_ascending():
    up, down = _lags(_vertical_run(None))
    # implemented: lag on descent like on ascent, and small (the fast-weight lag is ~0.2 s * v)
    assert down == pytest.approx(up, rel=0.35)
    assert max(up, down) < 0.12
    p_up, p_down = _lags(_vertical_run(printed_rule))
    # printed: the descent is filtered with the slow weight -> a much larger lag than ascent
    assert p_down > 2.0 * p_up
    assert p_down > 1.8 * down


def test_eq2_vertical_speed_estimate_is_signed():
    run_vz = []
    traj = S.Harmonic((0.0, 0.0, 1.0), (0.0, 0.0, 0.5), (1.0, 1.0, 8.0))
    recs = S.generate(S.PAPER_ANCHORS, traj, S.SynthConfig(duration_s=16.0, truth_rate_hz=None, imu_quat=True,
                                                            attitude_wxyz=(0.9, 0.3, -0.2, 0.25)))
    fusion = HeightFusion(S.PAPER_BASE_HEIGHT_M, None)
    for r in recs:
        if isinstance(r, ImuSample):
            fusion.on_imu(r)
        elif isinstance(r, BaroSample):
            fusion.on_baro(r)
            if r.location == "tag" and r.t_ns > 4e9:
                run_vz.append((fusion.estimate(r.t_ns).vz_mps, traj.velocity(r.t_ns * 1e-9)[2]))
    est, true = np.array(run_vz).T
    fast = np.abs(true) > 0.3
    assert np.all(np.sign(est[fast]) == np.sign(true[fast]))
    # strong enough to switch to the fast weight both ways (the leaky integrator under-reads the amplitude)
    assert np.all(np.abs(est[np.abs(true) > 0.35]) > HeightParams().v_threshold_mps)


# --- 3. law of cosines sign -----------------------------------------------------------------------------

def _exact_ranges(anchors, p):
    return {k: float(np.linalg.norm(np.asarray(p) - np.asarray(v))) for k, v in anchors.items()}


def _sgl_error(sgl, anchors, p):
    r = _exact_ranges(anchors, p)
    est = sgl.solve(0, r, {k: 0.1 for k in r}, p[2], 1e-4)
    return float(np.linalg.norm(est.p_m - np.asarray(p))), est


POINTS_IN_SQUARE = [(0.3, -0.7, 1.1), (-1.9, 1.2, 0.4), (1.5, 1.3, 1.5), (-0.5, 2.1, 0.8)]


def test_eq5_printed_plus_sign_gives_wrong_angle():
    a, b, p = np.array([-2.485, -2.485]), np.array([2.485, -2.485]), np.array([0.3, -0.7])
    ap, ab, bp = np.linalg.norm(p - a), np.linalg.norm(b - a), np.linalg.norm(p - b)
    true_angle = math.acos(np.dot(p - a, b - a) / (ap * ab))
    printed = math.acos(max(-1.0, min(1.0, (ap ** 2 + ab ** 2 + bp ** 2) / (2 * ap * ab))))
    cos_impl, clamped = sgl_module._cos_angle(ap, ab, bp)
    assert math.acos(cos_impl) == pytest.approx(true_angle, abs=1e-12)
    assert not clamped
    assert abs(printed - true_angle) > 0.3


@pytest.mark.parametrize("p", POINTS_IN_SQUARE)
def test_eq5_sgl_exact_with_minus_sign_wrong_with_printed_plus(p, monkeypatch):
    cell = S.make_cell(S.PAPER_ANCHORS)
    err, est = _sgl_error(SglEstimator(cell), S.PAPER_ANCHORS, p)
    assert err < 1e-9 and est.status is Status.OK

    def printed_cos(ap, side, other):
        c = (ap * ap + side * side + other * other) / (2.0 * ap * side)
        return (max(-1.0, min(1.0, c)), abs(c) > 1.0)

    monkeypatch.setattr(sgl_module, "_cos_angle", printed_cos)
    err_printed, _ = _sgl_error(SglEstimator(cell), S.PAPER_ANCHORS, p)
    assert err_printed > 0.2


def test_eq5_cosine_clamped_for_inconsistent_ranges():
    c, clamped = sgl_module._cos_angle(1.0, 5.0, 7.0)  # violates the triangle inequality
    assert c == -1.0 and clamped
    c, clamped = sgl_module._cos_angle(1.0, 5.0, 3.0)
    assert c == 1.0 and clamped


# --- 4. projected distances -------------------------------------------------------------------------------

def test_projected_distance_clamped_and_flagged_when_range_shorter_than_height_difference():
    cell = S.make_cell(S.PAPER_ANCHORS)
    sgl = SglEstimator(cell)
    p = (0.2, -0.3, 1.0)
    r = _exact_ranges(S.PAPER_ANCHORS, p)
    r["A"] = 0.5  # shorter than |dH| = 0.914 m: AP^2 < 0
    est = sgl.solve(0, r, {k: 0.1 for k in r}, p[2], 1e-4)
    assert np.all(np.isfinite(est.p_m)) and np.all(np.isfinite(est.cov_m2))
    assert est.status is not Status.OK
    assert "clamp" in est.reason


def test_projected_distance_uses_each_anchors_own_height():
    cell = S.make_cell(S.MIXED_ANCHORS)
    sgl = SglEstimator(cell)
    for p in [(-1.5, 1.2, 0.6), (1.2, 1.4, 2.0), (-1.0, -1.5, 0.4)]:
        err, est = _sgl_error(sgl, S.MIXED_ANCHORS, p)
        assert err < 1e-9 and est.status is Status.OK
        # printed: one common anchor height (the paper's coplanar cell) -> wrong projected distances
        mean_z = float(np.mean([v[2] for v in S.MIXED_ANCHORS.values()]))
        flat = {k: (v[0], v[1], mean_z) for k, v in S.MIXED_ANCHORS.items()}
        r = _exact_ranges(S.MIXED_ANCHORS, p)
        est_flat = SglEstimator(S.make_cell(flat)).solve(0, r, {k: 0.1 for k in r}, p[2], 1e-4)
        assert np.linalg.norm(est_flat.p_m - np.asarray(p)) > 0.05


# --- 5. general convex polygon ------------------------------------------------------------------------------

SKEWED_QUAD = {"A": (-3.0, -2.0, 2.0), "B": (3.0, -2.5, 2.0), "C": (4.0, 2.5, 2.0), "D": (-1.5, 2.0, 2.0)}
PENTAGON = {f"P{k}": (3.0 * math.cos(2 * math.pi * k / 5 + 0.3), 3.0 * math.sin(2 * math.pi * k / 5 + 0.3), 2.0 + 0.1 * k)
            for k in range(5)}
RECTANGLE = {"A": (-3.0, -2.0, 2.0), "B": (3.0, -2.0, 2.0), "C": (3.0, 2.0, 2.0), "D": (-3.0, 2.0, 2.0)}


def _printed_right_angle(sgl: SglEstimator) -> SglEstimator:
    """SGL with eq. (5) as printed: alpha-bar = (alpha + (90 deg - beta)) / 2 at every corner."""
    sgl.corners = tuple(dataclasses.replace(c, corner_rad=math.pi / 2) for c in sgl.corners)
    return sgl


@pytest.mark.parametrize("anchors", [SKEWED_QUAD, PENTAGON], ids=["skewed-quad", "pentagon"])
@pytest.mark.parametrize("p", [(0.3, -0.4, 1.0), (-0.9, 0.6, 0.5), (0.8, 0.9, 1.4)])
def test_sgl_exact_on_general_convex_polygon_printed_right_angle_is_not(anchors, p):
    cell = S.make_cell(anchors)
    err, est = _sgl_error(SglEstimator(cell), anchors, p)
    assert err < 1e-9
    assert est.status is Status.OK
    err_printed, _ = _sgl_error(_printed_right_angle(SglEstimator(cell)), anchors, p)
    assert err_printed > 0.05


def test_printed_right_angle_rule_is_fine_on_a_rectangle():
    """Control for the test above: on a rectangle both forms are exact."""
    cell = S.make_cell(RECTANGLE)
    p = (0.7, -0.4, 1.0)
    assert _sgl_error(SglEstimator(cell), RECTANGLE, p)[0] < 1e-9
    assert _sgl_error(_printed_right_angle(SglEstimator(cell)), RECTANGLE, p)[0] < 1e-9


def test_sgl_anchor_order_in_cell_file_does_not_matter():
    shuffled = {k: PENTAGON[k] for k in ["P3", "P0", "P4", "P1", "P2"]}
    err, est = _sgl_error(SglEstimator(S.make_cell(shuffled)), shuffled, (0.2, 0.1, 1.2))
    assert err < 1e-9 and est.status is Status.OK


@pytest.mark.parametrize("anchors", [S.PAPER_ANCHORS, SKEWED_QUAD, PENTAGON], ids=["square", "skewed-quad", "pentagon"])
def test_sgl_outside_polygon_is_lost(anchors):
    cell = S.make_cell(anchors)
    sgl = SglEstimator(cell)
    xy = np.array([v[:2] for v in anchors.values()])
    centre = xy.mean(axis=0)
    for angle in np.linspace(0, 2 * math.pi, 12, endpoint=False):
        direction = np.array([math.cos(angle), math.sin(angle)])
        # far enough out along this direction to be outside every edge of the polygon
        p = (*(centre + direction * (np.max(np.linalg.norm(xy - centre, axis=1)) + 0.5)), 1.0)
        _, est = _sgl_error(sgl, anchors, p)
        assert est.status is Status.LOST, (p, est.p_m, est.reason)
        assert "outside" in est.reason
        assert np.all(np.diag(est.cov_m2)[:2] >= 1.0)


def test_sgl_missing_range_says_so():
    cell = S.make_cell(S.PAPER_ANCHORS)
    r = _exact_ranges(S.PAPER_ANCHORS, (0.1, 0.2, 1.0))
    del r["C"]
    est = SglEstimator(cell).solve(0, r, {k: 0.1 for k in r}, 1.0, 1e-4)
    assert est.status is not Status.OK
    assert "missing" in est.reason and "C" in est.reason
