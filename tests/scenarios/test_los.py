import numpy as np
import pytest

from scenarios.los import segment_hits_boxes, segment_hits_capsules, segment_segment_distance

BOX_LO = np.array([[1.0, -0.5, -0.5]])
BOX_HI = np.array([[2.0, 0.5, 0.5]])


def test_box_between_anchor_and_tag_blocks():
    assert segment_hits_boxes(np.array([0.0, 0, 0]), np.array([3.0, 0, 0]), BOX_LO, BOX_HI)[0]


def test_clear_path_beside_the_box_does_not_block():
    assert not segment_hits_boxes(np.array([0.0, 1, 0]), np.array([3.0, 1, 0]), BOX_LO, BOX_HI)[0]


def test_segment_ending_before_the_box_does_not_block():
    assert not segment_hits_boxes(np.array([0.0, 0, 0]), np.array([0.9, 0, 0]), BOX_LO, BOX_HI)[0]


def test_axis_parallel_segment_outside_a_slab_misses():
    # Zero direction in y and z, outside the z slab: the parallel case must not divide by zero into a hit.
    assert not segment_hits_boxes(np.array([0.0, 0, 1]), np.array([3.0, 0, 1]), BOX_LO, BOX_HI)[0]


def test_table_top_blocks_a_tag_under_it_but_not_beside_it():
    lo, hi = np.array([[0.35, -1.7, 0.72]]), np.array([[1.55, -0.9, 0.76]])
    anchor = np.array([2.485, -2.485, 1.914])
    under = np.array([0.9, -1.3, 0.3])
    beside = np.array([1.0, -2.2, 0.3])  # between the table and the anchor: the ray never reaches the table
    assert segment_hits_boxes(anchor, under, lo, hi)[0]
    assert not segment_hits_boxes(anchor, beside, lo, hi)[0]


def test_vectorised_shapes():
    starts = np.zeros((5, 4, 3))
    ends = np.broadcast_to(np.array([3.0, 0, 0]), (5, 4, 3))
    assert segment_hits_boxes(starts, ends, np.repeat(BOX_LO, 2, 0), np.repeat(BOX_HI, 2, 0)).shape == (5, 4, 2)


def test_capsule_in_the_path_blocks_and_beside_it_does_not():
    a, b, r = np.array([[1.0, 0, -1]]), np.array([[1.0, 0, 1]]), np.array([0.15])
    assert segment_hits_capsules(np.array([0.0, 0, 0]), np.array([2.0, 0, 0]), a, b, r)[0]
    assert not segment_hits_capsules(np.array([0.0, 0.3, 0]), np.array([2.0, 0.3, 0]), a, b, r)[0]


def test_sphere_is_a_zero_length_capsule():
    c = np.array([[1.0, 0.1, 0.0]])
    assert segment_hits_capsules(np.array([0.0, 0, 0]), np.array([2.0, 0, 0]), c, c, np.array([0.11]))[0]
    assert not segment_hits_capsules(np.array([0.0, 0, 0]), np.array([2.0, 0, 0]), c, c, np.array([0.09]))[0]


@pytest.mark.parametrize("seed", range(5))
def test_segment_distance_matches_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    p1, q1, p2, q2 = rng.normal(size=(4, 200, 3))
    q2[:20] = p2[:20]  # some degenerate (point) segments
    d = segment_segment_distance(p1, q1, p2, q2)
    s = np.linspace(0, 1, 201)
    a = p1[:, None, :] + (q1 - p1)[:, None, :] * s[None, :, None]
    b = p2[:, None, :] + (q2 - p2)[:, None, :] * s[None, :, None]
    brute = np.linalg.norm(a[:, :, None, :] - b[:, None, :, :], axis=-1).min(axis=(1, 2))
    assert np.all(d <= brute + 1e-9)          # never larger than any sampled pair
    assert np.all(brute - d < 0.02)           # and close to the sampled minimum
