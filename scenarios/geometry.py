"""Per-range geometry: true ranges and the kind of obstacle (if any) on each anchor-to-tag segment."""
from __future__ import annotations

import numpy as np

from scenarios.los import segment_hits_boxes, segment_hits_capsules
from scenarios.world import BODY, LOS, Boxes


def true_ranges(anchors_m: np.ndarray, tag_m: np.ndarray) -> np.ndarray:
    """(T, K) Euclidean anchor-to-tag distances, metres; anchors (K, 3), tag (T, 3)."""
    return np.linalg.norm(tag_m[:, None, :] - anchors_m[None, :, :], axis=-1)


def obstacle_kind(anchors_m: np.ndarray, tag_m: np.ndarray, boxes: Boxes, cap_a: np.ndarray | None = None,
                  cap_b: np.ndarray | None = None, cap_radius: np.ndarray | None = None,
                  cap_kind: np.ndarray | None = None) -> np.ndarray:
    """(T, K) obstacle code of each range: LOS (0) when the segment anchor -> tag is clear, otherwise the
    most severe kind it crosses (BODY < ROBOT < FURNITURE < METAL). Capsules (T, M, 3) move with time; their
    kinds `cap_kind` (M,) default to BODY."""
    T, K = len(tag_m), len(anchors_m)
    start = np.broadcast_to(anchors_m[None, :, :], (T, K, 3))
    end = np.broadcast_to(tag_m[:, None, :], (T, K, 3))
    kind = np.full((T, K), LOS, dtype=int)
    if len(boxes):
        hits = segment_hits_boxes(start, end, boxes.lo, boxes.hi)  # (T, K, M)
        kind = np.max(np.where(hits, boxes.kind[None, None, :], LOS), axis=-1)
    if cap_a is not None and cap_a.shape[1]:
        caps = segment_hits_capsules(start, end, cap_a[:, None], cap_b[:, None], cap_radius)  # (T, K, M)
        codes = np.full(cap_a.shape[1], BODY) if cap_kind is None else np.asarray(cap_kind)
        kind = np.maximum(kind, np.max(np.where(caps, codes, LOS), axis=-1))
    return kind
