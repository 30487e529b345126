"""The worker's body as moving capsules (torso, head, arms, legs) for the line-of-sight test.

The posture (stand, squat, ladder) fixes the trunk and legs in the body frame (x forward, y left, z up,
origin on the support surface under the pelvis); the right arm follows the tag on the back of the right
hand through a two-link inverse kinematics with the elbow pointing down and out. All functions are
vectorised over time.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

CAPSULE_NAMES = (
    "torso_left", "torso_right", "head", "upper_arm_right", "forearm_right", "upper_arm_left",
    "forearm_left", "thigh_left", "thigh_right", "shank_left", "shank_right",
)


@dataclass(frozen=True, eq=False)
class BodyCapsules:
    """Capsules over time: `a`, `b` (T, M, 3) axis end points (world, m), `radius` (M,) m, `names` (M,)."""

    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray
    names: tuple[str, ...] = CAPSULE_NAMES


def posture_params(body: Mapping[str, Any], posture: str) -> dict[str, Any]:
    """The posture table of body.toml, with `like = "stand"` resolved."""
    postures = body["posture"]
    if posture not in postures:
        raise ValueError(f"unknown posture {posture!r} (known: {', '.join(sorted(postures))})")
    p = dict(postures[posture])
    if "like" in p:
        base = dict(postures[p.pop("like")])
        base.update(p)
        p = base
    return p


def two_link_elbow(shoulder: np.ndarray, wrist: np.ndarray, l1: float, l2: float, pole: np.ndarray) -> np.ndarray:
    """Elbow position (T, 3) of a two-link arm from shoulder to wrist (T, 3), link lengths l1, l2 (m).

    The elbow lies in the plane of the shoulder-wrist line and `pole` (a direction, (3,) or (T, 3)); an
    out-of-reach wrist straightens the arm toward it (the tag then sits beyond the fingertips, harmless
    for occlusion).
    """
    d_vec = wrist - shoulder
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    u = d_vec / np.maximum(d, 1e-9)
    d_c = np.clip(d, abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
    a = (l1 ** 2 - l2 ** 2 + d_c ** 2) / (2 * d_c)
    h = np.sqrt(np.maximum(l1 ** 2 - a ** 2, 0.0))
    pole = np.broadcast_to(pole, d_vec.shape)
    v = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    v_norm = np.linalg.norm(v, axis=-1, keepdims=True)
    # A pole parallel to the arm leaves the plane undefined: fall back to straight down.
    v = np.where(v_norm > 1e-6, v / np.maximum(v_norm, 1e-9), np.array([0.0, 0.0, -1.0]))
    return shoulder + a * u + h * v


def _to_world(p_body: np.ndarray, origin: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Body-frame points (T, ..., 3) to world: rotate by yaw (T,) about z, add origin (T, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    extra = p_body.ndim - 2  # dimensions between time and xyz
    shape = (-1,) + (1,) * extra
    c, s = c.reshape(shape), s.reshape(shape)
    o = origin.reshape((len(yaw),) + (1,) * extra + (3,))
    x, y, z = p_body[..., 0], p_body[..., 1], p_body[..., 2]
    return np.stack([c * x - s * y, s * x + c * y, z], axis=-1) + o


def _to_body(p_world: np.ndarray, origin: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    d = p_world - origin
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=-1)


def body_capsules(body: Mapping[str, Any], posture: str, origin_m: np.ndarray, yaw_rad: np.ndarray,
                  tag_m: np.ndarray) -> BodyCapsules:
    """Capsules of the worker at every instant.

    body: the parsed body.toml. posture: "stand", "squat" or "ladder". origin_m: (T, 3) support point
    under the pelvis (world, m; z is the floor or the ladder step). yaw_rad: (T,) facing direction.
    tag_m: (T, 3) tag position on the back of the right hand (world, m).
    """
    p = posture_params(body, posture)
    T = len(yaw_rad)
    px = float(p.get("pelvis_x_m", 0.0))
    pz = float(p["pelvis_z_m"])
    tx, tz = p["torso_top"]
    hx, hz = p["head_centre"]
    gap = float(body["torso_half_gap_m"])
    shw = float(body["shoulder_half_width_m"])
    hip = float(p["hip_half_width_m"])
    knee_w = float(p.get("knee_half_width_m", hip))
    kx, kz = p["knee"]
    ax, az = p["ankle"]
    l1, l2 = float(body["upper_arm_m"]), float(body["forearm_m"])

    fixed = np.array([
        [[px, gap, pz], [tx, gap, tz]],            # torso_left
        [[px, -gap, pz], [tx, -gap, tz]],          # torso_right
        [[hx, 0.0, hz], [hx, 0.0, hz]],            # head (sphere)
        [[px, hip, pz], [kx, knee_w, kz]],         # thigh_left
        [[px, -hip, pz], [kx, -knee_w, kz]],       # thigh_right
        [[kx, knee_w, kz], [ax, hip, az]],         # shank_left
        [[kx, -knee_w, kz], [ax, -hip, az]],       # shank_right
    ])
    fixed_w = _to_world(np.broadcast_to(fixed, (T,) + fixed.shape), origin_m, yaw_rad)  # (T, 7, 2, 3)

    shoulder_r = np.broadcast_to(np.array([tx, -shw, tz]), (T, 3))
    shoulder_l = np.broadcast_to(np.array([tx, shw, tz]), (T, 3))
    tag_b = _to_body(tag_m, origin_m, yaw_rad)
    # The wrist sits `wrist_to_tag_m` back from the tag toward the shoulder: the forearm must not
    # contain the tag itself, or every ray would start inside the arm.
    to_shoulder = shoulder_r - tag_b
    wrist_r = tag_b + float(body["wrist_to_tag_m"]) * to_shoulder / np.maximum(
        np.linalg.norm(to_shoulder, axis=-1, keepdims=True), 1e-9)
    pole = np.array(body["elbow_pole"], float)
    elbow_r = two_link_elbow(shoulder_r, wrist_r, l1, l2, pole)
    hand_l = np.broadcast_to(np.array(p["left_hand"], float), (T, 3))
    elbow_l = two_link_elbow(shoulder_l, hand_l, l1, l2, pole * np.array([1.0, -1.0, 1.0]))
    arms_b = np.stack([
        np.stack([shoulder_r, elbow_r], axis=1),
        np.stack([elbow_r, wrist_r], axis=1),
        np.stack([shoulder_l, elbow_l], axis=1),
        np.stack([elbow_l, hand_l], axis=1),
    ], axis=1)  # (T, 4, 2, 3)
    arms_w = _to_world(arms_b, origin_m, yaw_rad)

    caps = np.concatenate([fixed_w[:, :3], arms_w, fixed_w[:, 3:]], axis=1)  # CAPSULE_NAMES order
    radius = np.array([
        body["torso_radius_m"], body["torso_radius_m"], body["head_radius_m"],
        body["upper_arm_radius_m"], body["forearm_radius_m"], body["upper_arm_radius_m"],
        body["forearm_radius_m"], body["thigh_radius_m"], body["thigh_radius_m"],
        body["shank_radius_m"], body["shank_radius_m"],
    ], float)
    return BodyCapsules(a=caps[:, :, 0], b=caps[:, :, 1], radius=radius)
