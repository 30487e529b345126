"""Smooth, seeded motions of the worker's hand: minimum-jerk moves between via points with dwells,
plus postural sway and physiological tremor (sums of sinusoids), all evaluable at any time.

The drill tasks repeat a cycle of via points (scenario data) until the duration is filled; every
visit draws its own via-point perturbation, movement time and dwell from the seed, so two seeds give
two different but equally plausible performances of the same task.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation


def min_jerk_profile(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on tau in [0, 1] (Flash & Hogan
    1985): zero velocity and acceleration at both ends, the classic model of a human point-to-point reach."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def _ramp_distance(x: np.ndarray) -> np.ndarray:
    """Integral of the minimum-jerk profile from 0 to x (x in [0, 1]): x^4 (2.5 - 3 x + x^2); 0.5 at x = 1."""
    return x ** 4 * (2.5 + x * (-3.0 + x))


def cruise_profile(tau: np.ndarray, ramp: float) -> np.ndarray:
    """Position profile s(tau) on tau in [0, 1] of a move at constant speed between two smooth ramps: the
    speed rises from 0 along a minimum-jerk profile during the first `ramp` of the duration (0 < ramp <= 0.5),
    stays at 1 / (1 - ramp) (the cruise, in path lengths per duration) and falls symmetrically at the end.
    Velocity and acceleration are continuous and zero at both ends: a lunge or a walk at a stated speed."""
    tau = np.clip(tau, 0.0, 1.0)
    v = 1.0 / (1.0 - ramp)
    up = v * ramp * _ramp_distance(np.minimum(tau, ramp) / ramp)
    down = v * ramp * _ramp_distance(np.clip(1.0 - tau, 0.0, ramp) / ramp)
    return np.where(tau < ramp, up, np.where(tau > 1.0 - ramp, 1.0 - down, v * (0.5 * ramp + tau - ramp)))


@dataclass(frozen=True, eq=False)
class PiecewiseMinJerk:
    """Consecutive segments: segment i moves from p0[i] to p1[i] during [t0[i], t0[i] + dur[i]] (s, m).
    A dwell is a segment with p0 == p1. Before the first segment the path rests at p0[0], after the last
    at p1[-1]. `ramp` (optional, per segment): 0 for a minimum-jerk move, in (0, 0.5] for a
    `cruise_profile` move with that ramp fraction."""

    t0: np.ndarray
    dur: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    ramp: np.ndarray | None = None

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        i = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, len(self.t0) - 1)
        tau = (t - self.t0[i]) / self.dur[i]
        s = min_jerk_profile(tau)
        if self.ramp is not None:
            r = self.ramp[i]
            cruising = r > 0.0
            if np.any(cruising):
                s = np.where(cruising, cruise_profile(tau, np.where(cruising, r, 0.5)), s)
        return self.p0[i] + (self.p1[i] - self.p0[i]) * s[..., None]


def cycle_path(cycle: Sequence[Mapping[str, Any]], duration_s: float, rng: np.random.Generator, *,
               via_sd_m: Sequence[float], move_scale: Sequence[float], dwell_scale: Sequence[float],
               transform=lambda p: p) -> PiecewiseMinJerk:
    """Repeat `cycle` (entries with `p_m` (world, m), `move_s`, `dwell_s`) until `duration_s` is covered.

    The hand starts resting at the first via point. Each visit perturbs the via point by N(0, via_sd_m)
    per axis, scales the movement time by U(move_scale) and the dwell by U(dwell_scale). `transform`
    maps paper-frame points into the simulated cell.
    """
    sd = np.asarray(via_sd_m, float)
    t0, dur, p0, p1 = [], [], [], []
    t = 0.0
    current = transform(np.asarray(cycle[0]["p_m"], float)) + rng.normal(0.0, sd)
    k = 0
    while t < duration_s:
        step = cycle[k % len(cycle)]
        k += 1
        if k > 1:  # the first entry is where the hand starts: no move to it
            target = transform(np.asarray(step["p_m"], float)) + rng.normal(0.0, sd)
            move = float(step["move_s"]) * rng.uniform(*move_scale)
            t0.append(t); dur.append(move); p0.append(current); p1.append(target)
            t += move
            current = target
        dwell = float(step["dwell_s"]) * rng.uniform(*dwell_scale)
        t0.append(t); dur.append(max(dwell, 1e-3)); p0.append(current); p1.append(current)
        t += dwell
    return PiecewiseMinJerk(np.array(t0), np.array(dur), np.array(p0), np.array(p1))


@dataclass(frozen=True, eq=False)
class SumOfSines:
    """x(t) = sum_k amp[k] * sin(2 pi freq[k] t + phase[k]); amp and phase (N, D), freq (N,) Hz."""

    freq: np.ndarray
    amp: np.ndarray
    phase: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator, n: int, f_range_hz: Sequence[float], amp: Sequence[float] | float,
             dims: int) -> "SumOfSines":
        """n random components with frequencies U(f_range_hz) and amplitudes such that the RMS of each
        dimension is `amp` (so `amp` is the sway's standard deviation, m or rad)."""
        amp = np.broadcast_to(np.asarray(amp, float), (dims,))
        freq = rng.uniform(*f_range_hz, size=n)
        weights = rng.uniform(0.5, 1.0, size=(n, dims))
        # RMS of a sum of independent sines = sqrt(sum a_k^2 / 2)
        scale = amp / np.sqrt(np.sum(weights ** 2, axis=0) / 2.0)
        return cls(freq, weights * scale, rng.uniform(0.0, 2 * np.pi, size=(n, dims)))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        arg = 2 * np.pi * self.freq[:, None] * t[None, :]  # (N, T)
        return np.einsum("nd,ndt->td", self.amp, np.sin(arg[:, None, :] + self.phase[:, :, None]))


@dataclass(frozen=True, eq=False)
class WorkerMotion:
    """The worker during one run: the tag on the back of the right hand, the support point under the
    pelvis and the facing direction, as functions of time (s). World frame, metres, radians. `stance`
    (optional) moves the support point (the worker steps); without it the worker stands at `origin_m`."""

    path: PiecewiseMinJerk
    hand_sway: SumOfSines
    tremor: SumOfSines
    origin_m: np.ndarray            # (3,) support point under the pelvis (z: floor or ladder step)
    body_sway: SumOfSines           # (x, y) of the pelvis
    yaw_rad: float
    yaw_sway: SumOfSines            # (1,)
    hand_rpy_rad: np.ndarray        # (3,) hand attitude relative to the facing direction
    hand_att_sway: SumOfSines       # (3,) roll, pitch, yaw wobble
    posture: str
    room_min_m: np.ndarray
    room_max_m: np.ndarray
    wall_margin_m: float = 0.1
    stance: PiecewiseMinJerk | None = None

    def tag(self, t: np.ndarray) -> np.ndarray:
        """(T, 3) tag position, kept `wall_margin_m` inside the room."""
        p = self.path(t) + self.hand_sway(t) + self.tremor(t)
        return np.clip(p, self.room_min_m + self.wall_margin_m, self.room_max_m - self.wall_margin_m)

    def origin(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        o = np.broadcast_to(self.origin_m, (len(t), 3)).copy() if self.stance is None else self.stance(t)
        o[:, :2] += self.body_sway(t)
        return o

    def yaw(self, t: np.ndarray) -> np.ndarray:
        return self.yaw_rad + self.yaw_sway(t)[:, 0]

    def tag_rotation(self, t: np.ndarray) -> Rotation:
        """Attitude of the IMU (sensor to world): x along the fingers, z out of the back of the hand."""
        rpy = self.hand_rpy_rad + self.hand_att_sway(t)
        rpy[:, 2] += self.yaw(t)
        return Rotation.from_euler("ZYX", rpy[:, ::-1])


def worker_motion(scn: Mapping[str, Any], duration_s: float, rng: np.random.Generator, transform,
                  room_min_m: np.ndarray, room_max_m: np.ndarray) -> WorkerMotion:
    """Build the seeded worker motion of a drill-task scenario (its [worker] and [motion] tables)."""
    w, m = scn["worker"], scn["motion"]
    origin_xy = transform(np.array([*w["origin_xy_m"], 0.0]))[:2] + rng.normal(0.0, w.get("origin_sd_m", 0.0), 2)
    origin = np.array([*origin_xy, float(w.get("support_z_m", 0.0))])
    yaw = np.deg2rad(float(w["facing_deg"]) + rng.normal(0.0, w.get("facing_sd_deg", 0.0)))
    path = cycle_path(m["cycle"], duration_s + 1.0, rng, via_sd_m=m["via_sd_m"], move_scale=m["move_scale"],
                      dwell_scale=m["dwell_scale"], transform=transform)
    return dressed_motion(w, m, rng, path, origin, float(yaw), room_min_m, room_max_m)


def dressed_motion(w: Mapping[str, Any], m: Mapping[str, Any], rng: np.random.Generator, path, origin_m: np.ndarray,
                   yaw_rad: float, room_min_m: np.ndarray, room_max_m: np.ndarray,
                   stance: PiecewiseMinJerk | None = None) -> WorkerMotion:
    """A hand path dressed as a person: hand wander, tremor, body sway, facing and hand-attitude wobble drawn
    from `rng` with the amplitudes of a scenario's [worker] (`w`) and [motion] (`m`) tables."""
    return WorkerMotion(
        path=path,
        hand_sway=SumOfSines.draw(rng, 4, m["hand_sway_hz"], m["hand_sway_m"], 3),
        tremor=SumOfSines.draw(rng, 3, m["tremor_hz"], m["tremor_m"], 3),
        origin_m=origin_m,
        body_sway=SumOfSines.draw(rng, 3, w["sway_hz"], w["sway_m"], 2),
        yaw_rad=yaw_rad,
        yaw_sway=SumOfSines.draw(rng, 3, w["sway_hz"], np.deg2rad(w["yaw_sway_deg"]), 1),
        hand_rpy_rad=np.deg2rad(np.asarray(m["hand_rpy_deg"], float)),
        hand_att_sway=SumOfSines.draw(rng, 4, m["hand_sway_hz"], np.deg2rad(m["hand_att_sway_deg"]), 3),
        posture=str(w["posture"]),
        room_min_m=room_min_m,
        room_max_m=room_max_m,
        stance=stance,
    )
