"""Line of sight: does the straight segment from an anchor to the tag cross an obstacle?

Obstacles are axis-aligned boxes (furniture) and capsules (body segments: a line segment swept by a
radius; a sphere is a capsule of zero length). Everything is vectorised over leading dimensions with
numpy broadcasting: rays of shape (..., 3) against obstacles of shape (M, 3).
"""
from __future__ import annotations

import numpy as np

_EPS = 1e-12


def segment_hits_boxes(start: np.ndarray, end: np.ndarray, box_min: np.ndarray, box_max: np.ndarray) -> np.ndarray:
    """Which boxes each segment crosses (slab method).

    start, end: (..., 3) segment end points, metres. box_min, box_max: (M, 3) box corners.
    Returns a bool array (..., M): True when the closed segment intersects the box.
    """
    start = np.asarray(start, float)[..., None, :]
    d = np.asarray(end, float)[..., None, :] - start
    lo = np.asarray(box_min, float)
    hi = np.asarray(box_max, float)
    parallel = np.abs(d) < _EPS
    safe_d = np.where(parallel, 1.0, d)
    t1 = (lo - start) / safe_d
    t2 = (hi - start) / safe_d
    t_near = np.where(parallel, -np.inf, np.minimum(t1, t2))
    t_far = np.where(parallel, np.inf, np.maximum(t1, t2))
    # A segment parallel to a slab misses the box when it lies outside that slab.
    outside_slab = parallel & ((start < lo) | (start > hi))
    t_enter = np.maximum(t_near.max(axis=-1), 0.0)
    t_exit = np.minimum(t_far.min(axis=-1), 1.0)
    return (t_enter <= t_exit) & ~outside_slab.any(axis=-1)


def segment_segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Shortest distance between segments [p1, q1] and [p2, q2] (all (..., 3), broadcast), metres.

    Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9), with the degenerate
    cases (a segment of zero length) handled so a sphere is a capsule whose two ends coincide.
    """
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    f = np.einsum("...i,...i", d2, r)
    c = np.einsum("...i,...i", d1, r)
    b = np.einsum("...i,...i", d1, d2)
    denom = a * e - b * b
    a_ok = a > _EPS
    e_ok = e > _EPS
    safe_a = np.where(a_ok, a, 1.0)
    safe_e = np.where(e_ok, e, 1.0)
    # s on segment 1 from the infinite-line solution (0 when parallel), then t, then re-clamp s.
    s = np.where(denom > _EPS, np.clip((b * f - c * e) / np.where(denom > _EPS, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    t_clamped = np.clip(t, 0.0, 1.0)
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = t_clamped
    # Degenerate segments.
    s = np.where(~a_ok, 0.0, s)
    t = np.where(~e_ok, np.where(a_ok, t, 0.0), t)
    s = np.where(a_ok & ~e_ok, np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where(~a_ok & e_ok, np.clip(f / safe_e, 0.0, 1.0), t)
    c1 = p1 + d1 * s[..., None]
    c2 = p2 + d2 * t[..., None]
    return np.linalg.norm(c1 - c2, axis=-1)


def segment_hits_capsules(start: np.ndarray, end: np.ndarray, cap_a: np.ndarray, cap_b: np.ndarray,
                          radius: np.ndarray) -> np.ndarray:
    """Which capsules each segment crosses.

    start, end: (..., 3) segments. cap_a, cap_b: (..., M, 3) capsule axis end points (the leading
    dimensions broadcast against the segments', so body capsules can move with time). radius: (M,) or
    (..., M) metres. Returns bool (..., M).
    """
    s = np.asarray(start, float)[..., None, :]
    e = np.asarray(end, float)[..., None, :]
    dist = segment_segment_distance(s, e, np.asarray(cap_a, float), np.asarray(cap_b, float))
    return dist < np.asarray(radius, float)
