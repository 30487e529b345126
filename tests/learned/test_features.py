"""Per-tick features: held and filled ranges, the clipped prior, the normalisation."""
from __future__ import annotations

import numpy as np

from hrc_localizer.frontend import RangeObs, TickInputs
from hrc_localizer.height import HeightEstimate
from hrc_localizer.learned.features import FeatureExtractor, Normalization, unit_window
from tests.learned import synthetic

CELL = synthetic.paper_cell()
NORM = Normalization.for_room(synthetic.ROOM_MIN_M, synthetic.ROOM_MAX_M, CELL.positions_m())


def _inputs(t_ns, p_m, anchors=("A", "B", "C", "D"), range_t_ns=None, height=True):
    latest = {}
    for a in anchors:
        d = float(np.linalg.norm(np.array(CELL.anchor(a).position_m) - p_m))
        latest[a] = RangeObs(t_ns if range_t_ns is None else range_t_ns, a, d, 0.1)
    h = HeightEstimate(t_ns, float(p_m[2]), 0.01, 0.0, "dual") if height else None
    return TickInputs(t_ns, tuple(latest.values()), latest, h, (), ())


def test_normalization_maps_room_box_to_unit_cube_and_back():
    lo, hi = np.array(synthetic.ROOM_MIN_M), np.array(synthetic.ROOM_MAX_M)
    np.testing.assert_allclose(NORM.pos_to_unit(lo), 0.0)
    np.testing.assert_allclose(NORM.pos_to_unit(hi), 1.0)
    p = np.array([0.3, -1.2, 0.9])
    np.testing.assert_allclose(NORM.unit_to_pos(NORM.pos_to_unit(p)), p)
    # the range scale is the farthest room corner from any anchor: A (-2.485, -2.485, 1.914) to (3.5, 2.5, 0)
    assert NORM.range_max_m == np.linalg.norm(np.array([3.5, 2.5, 0.0]) - np.array([-2.485, -2.485, 1.914]))
    assert Normalization.from_dict(NORM.to_dict()) == NORM


def test_noise_free_ranges_pass_through_and_prior_is_the_sgl_fix():
    fx = FeatureExtractor(CELL, CELL.anchor_ids, NORM)
    p = np.array([0.5, -0.7, 1.1])
    f = fx.step(_inputs(0, p))
    np.testing.assert_allclose(f.ranges_m, np.linalg.norm(CELL.positions_m() - p, axis=1))
    np.testing.assert_allclose(f.prior_m, p, atol=1e-9)
    assert not f.held.any() and not f.filled.any() and not f.prior_held


def test_range_repeated_at_next_tick_is_held_with_its_age():
    fx = FeatureExtractor(CELL, CELL.anchor_ids, NORM)
    p = np.array([0.0, 0.0, 1.0])
    fx.step(_inputs(0, p))
    f = fx.step(_inputs(200_000_000, p, range_t_ns=0))  # same range objects, 0.2 s later
    assert f.held.all() and not f.filled.any()
    np.testing.assert_allclose(f.age_s, 0.2)


def test_missing_anchor_is_filled_with_the_priors_predicted_range():
    fx = FeatureExtractor(CELL, CELL.anchor_ids, NORM)
    p = np.array([1.0, 1.0, 1.2])
    fx.step(_inputs(0, p))
    f = fx.step(_inputs(50_000_000, p, anchors=("A", "B", "C")))  # D not heard within the age limit
    assert list(f.filled) == [False, False, False, True]
    # SGL without D still has corner B's estimate; the filled value is the distance from the prior to D
    assert abs(f.ranges_m[3] - np.linalg.norm(f.prior_m - np.array(CELL.anchor("D").position_m))) < 1e-12
    assert np.isfinite(f.age_s[:3]).all() and np.isinf(f.age_s[3])


def test_prior_outside_the_room_is_clipped_to_the_room_box():
    fx = FeatureExtractor(CELL, CELL.anchor_ids, NORM)
    # ranges consistent with a point far outside the room: SGL's fix is out there, the prior is clipped
    f = fx.step(_inputs(0, np.array([9.0, 0.0, 1.0])))
    assert np.all(f.prior_m >= np.array(synthetic.ROOM_MIN_M)) and np.all(f.prior_m <= np.array(synthetic.ROOM_MAX_M))
    r, p = unit_window([f], NORM)
    assert p.min() >= 0.0 and p.max() <= 1.0 and p.dtype == np.float32


def test_no_height_holds_the_last_prior():
    fx = FeatureExtractor(CELL, CELL.anchor_ids, NORM)
    p = np.array([0.2, 0.4, 0.8])
    first = fx.step(_inputs(0, p))
    f = fx.step(_inputs(50_000_000, p + 0.5, height=False))  # SGL is lost without a height
    assert f.prior_held
    np.testing.assert_array_equal(f.prior_m, first.prior_m)


def test_before_any_fix_the_prior_is_the_room_centre_at_the_barometric_height():
    fx = FeatureExtractor(CELL, CELL.anchor_ids, NORM)
    inputs = _inputs(0, np.array([0.2, 0.4, 0.8]), anchors=())  # height but no range
    f = fx.step(inputs)
    assert f.prior_held and f.filled.all()
    np.testing.assert_allclose(f.prior_m, [0.0, 0.0, 0.8])
