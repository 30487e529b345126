"""Near-field scenarios: the worker shares the Panda's workspace while the robot works its cycle, and once
per run the hand comes to the robot (a hand-over, a reach into the shared zone, a lunge, ...).

Geometry is written in the robot's frame (`RobotFrame`: origin under the Panda base, x the robot's forward,
y its left, z the world height above the floor), so a scenario follows the robot to any cell. The worker
works at a few via points (as in the drill tasks); at the event the hand leaves the work from rest, moves to
its target, dwells, withdraws to the work and the work goes on. The target is placed where the robot's end
effector (or a fixed point of the shared zone) is at the arrival time of the *nominal* cycle
(`robot_cycle.NominalCycle`): a hand-over timed to the cycle. When the target is out of comfortable reach the
worker steps toward it (and back), never into the robot table.

Timeline of the event (run time, s): go -> [prepare: the hand moves to `start_distance_m` from the target]
-> approach (minimum-jerk over `move_s`, or at `speed_mps` between smooth ramps) -> arrive -> dwell ->
leave -> withdraw -> back (a run shorter than that is the start of the full one). `dropout` silences the tag for `duration_s` from the moment the approaching hand
is `at_separation_m` from the nominal arm.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from scenarios.body import posture_params
from scenarios.robot_cycle import NominalCycle, nominal_cycle
from scenarios.trajectories import PiecewiseMinJerk, WorkerMotion, cycle_path, dressed_motion
from scenarios.world import robot_table_box

TARGETS = ("ee", "point")
SEPARATION_SCAN_HZ = 200.0   # the approach is scanned this finely for the dropout's separation crossing
_REST_S = 1e-3               # duration of the zero-length "rest" segments that hold a path still


@dataclass(frozen=True)
class RobotFrame:
    """The robot table's frame: origin_xy (world, m) under the Panda base, yaw_rad of the base about z."""

    origin_xy: tuple[float, float]
    yaw_rad: float

    @classmethod
    def of(cls, cell) -> "RobotFrame":
        x, y, _ = cell.robot_base_position_m
        return cls((float(x), float(y)), float(np.deg2rad(cell.robot_base_rpy_deg[2])))

    def rotate(self, v_xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        v = np.asarray(v_xy, float)
        return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)

    def point(self, p: np.ndarray) -> np.ndarray:
        """World position of robot-frame point(s) p (..., 3): x, y rotated and moved, z unchanged."""
        p = np.asarray(p, float)
        out = p.copy()
        out[..., :2] = np.asarray(self.origin_xy) + self.rotate(p[..., :2])
        return out


@dataclass(frozen=True)
class NearFieldEvent:
    """What the event did (world frame, m, s): the times of its phases, the robot point aimed at, the hand's
    target and start, the stance before and at the target, the approach speed (cruise) and the tag's
    silent windows it scripted. `as_dict()` goes into the run's metadata."""

    go_s: float
    approach_s: float
    arrive_s: float
    leave_s: float
    back_s: float
    robot_point_m: tuple[float, float, float]
    target_m: tuple[float, float, float]
    approach_from_m: tuple[float, float, float]
    stance_from_m: tuple[float, float, float]
    stance_at_target_m: tuple[float, float, float]
    cruise_speed_mps: float | None
    silent: tuple[Mapping[str, float], ...] = field(default_factory=tuple)

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["silent"] = [dict(w) for w in self.silent]
        return d


class _Segments:
    """A growing list of path segments (start time, duration, from, to, cruise ramp fraction)."""

    def __init__(self) -> None:
        self.t0, self.dur, self.p0, self.p1, self.ramp = [], [], [], [], []

    def add(self, t0: float, dur: float, p0, p1, ramp: float = 0.0) -> None:
        self.t0.append(t0); self.dur.append(max(dur, _REST_S)); self.ramp.append(ramp)
        self.p0.append(np.asarray(p0, float)); self.p1.append(np.asarray(p1, float))

    def extend(self, path: PiecewiseMinJerk, shift_s: float = 0.0) -> None:
        for t0, dur, p0, p1 in zip(path.t0, path.dur, path.p0, path.p1):
            self.add(t0 + shift_s, dur, p0, p1)

    def path(self) -> PiecewiseMinJerk:
        ramp = np.array(self.ramp)
        return PiecewiseMinJerk(np.array(self.t0), np.array(self.dur), np.array(self.p0), np.array(self.p1),
                                ramp if np.any(ramp > 0) else None)


def _work_until(path: PiecewiseMinJerk, t_end: float) -> tuple[_Segments, np.ndarray]:
    """The work path's segments up to t_end with the hand at rest at t_end (a move that would still be under
    way is left out: the worker stays where the last move ended), and where the hand rests."""
    seg, rest = _Segments(), np.asarray(path.p0[0], float)
    for t0, dur, p0, p1 in zip(path.t0, path.dur, path.p0, path.p1):
        if t0 >= t_end or (t0 + dur > t_end and not np.array_equal(p0, p1)):
            break
        seg.add(t0, min(dur, t_end - t0), p0, p1)
        rest = np.asarray(p1, float)
    end = seg.t0[-1] + seg.dur[-1] if seg.t0 else 0.0
    if end < t_end:
        seg.add(end, t_end - end, rest, rest)
    return seg, rest


def _horizontal_unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else fallback


def _rotate_z(v: np.ndarray, angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


class _Stepper:
    """Where the worker stands to reach a hand target: the right shoulder (posture geometry) within `reach_m`
    (horizontally) of the target, stepping along the line to it, never closer to the robot table than
    `clearance_m` (a target beyond that is reached by a stretched arm)."""

    def __init__(self, body: Mapping[str, Any], posture: str, yaw_rad: float, table_lo, table_hi,
                 reach_m: float, clearance_m: float) -> None:
        p = posture_params(body, posture)
        tx, _ = p["torso_top"]
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        shw = float(body["shoulder_half_width_m"])
        self.shoulder_xy = np.array([c * tx + s * shw, s * tx - c * shw])  # (tx, -shw) turned by the yaw
        self.lo = np.asarray(table_lo[:2], float) - clearance_m
        self.hi = np.asarray(table_hi[:2], float) + clearance_m
        self.reach_m = reach_m

    def _inside_table(self, xy: np.ndarray) -> bool:
        return bool(np.all(xy > self.lo) and np.all(xy < self.hi))

    def _step(self, stance: np.ndarray, step_xy: np.ndarray) -> np.ndarray:
        """The longest part of a step that keeps the body out of the table."""
        for frac in np.linspace(1.0, 0.0, 21):
            xy = stance[:2] + frac * step_xy
            if not self._inside_table(xy):
                return np.array([xy[0], xy[1], stance[2]])
        return stance.copy()

    def stance_for(self, stance: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Where to stand to reach `target` from `stance`: a step just long enough, if any is needed."""
        gap = target[:2] - (stance[:2] + self.shoulder_xy)
        dist = float(np.linalg.norm(gap))
        if dist <= self.reach_m:
            return stance.copy()
        return self._step(stance, gap / dist * (dist - self.reach_m))

    def carrying(self, stance: np.ndarray, target: np.ndarray, carry_xy: np.ndarray) -> np.ndarray:
        """Where to stand so that the hand, held at `carry_xy` (world offset from the stance), is at `target`."""
        return self._step(stance, target[:2] - carry_xy - stance[:2])


def _approach_timing(a: Mapping[str, Any]) -> tuple[float, float]:
    """(duration s, cruise ramp fraction) of the approach: `move_s` with a minimum-jerk profile, or the run-up
    (start_distance_m - standoff_m) at `speed_mps` between smooth ramps of `ramp_s`."""
    speed = float(a["speed_mps"])
    if speed <= 0.0:
        return float(a["move_s"]), 0.0
    run_up = float(a["start_distance_m"]) - float(a["standoff_m"])
    if run_up <= 0.0:
        raise ValueError("approach.speed_mps needs approach.start_distance_m > approach.standoff_m (the run-up)")
    dur = run_up / speed + float(a["ramp_s"])
    if not 0.0 < float(a["ramp_s"]) <= dur / 2:
        raise ValueError(f"approach.ramp_s must be in (0, {dur / 2:.3f}] s for this run-up")
    return dur, float(a["ramp_s"]) / dur


@dataclass(frozen=True)
class _Place:
    """Where the worker stands (stance_m, world, support height in z) and faces (yaw_rad; unit vectors
    facing_xy and left_xy), and the shift (world, m) that moves the work spots with the worker."""

    stance_m: np.ndarray
    yaw_rad: float
    facing_xy: np.ndarray
    left_xy: np.ndarray
    shift_m: np.ndarray


def _worker_place(w: Mapping[str, Any], frame: RobotFrame, rng: np.random.Generator) -> _Place:
    """The scenario's stance and facing, moved by the run's drawn offsets and a small per-seed jitter."""
    yaw = frame.yaw_rad + np.deg2rad(float(w["facing_deg"]) + float(w["facing_offset_deg"])
                                     + rng.normal(0.0, float(w["facing_sd_deg"])))
    facing, left = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    shift_xy = float(w["offset_forward_m"]) * facing + float(w["offset_left_m"]) * left \
        + rng.normal(0.0, float(w["origin_sd_m"]), 2)
    shift = np.array([*shift_xy, 0.0])
    stance = frame.point(np.array([*w["stance_m"], float(w["support_z_m"])])) + shift
    return _Place(stance, float(yaw), facing, left, shift)


def _carry_pose(a: Mapping[str, Any]) -> np.ndarray | None:
    carry = np.asarray(a["carry_m"], float)
    if carry.shape not in ((0,), (3,)):
        raise ValueError(f"approach.carry_m must be [] or [forward, left, height] (m), got {a['carry_m']!r}")
    return carry if carry.shape == (3,) else None


def nearfield_motion(scn: Mapping[str, Any], duration_s: float, rng: np.random.Generator, cell, room_lo, room_hi,
                     body: Mapping[str, Any], table: Mapping[str, Any]) -> tuple[WorkerMotion, NominalCycle,
                                                                               NearFieldEvent]:
    """The worker's motion, the nominal robot cycle and the event of near-field scenario `scn` in `cell`."""
    from robot_bridge.panda_model import load_panda

    w, m, a, r = scn["worker"], scn["motion"], scn["approach"], scn["robot"]
    if a["target"] not in TARGETS:
        raise ValueError(f"approach.target must be one of {', '.join(TARGETS)}, got {a['target']!r}")
    panda = load_panda(cell.robot_base_position_m, cell.robot_base_rpy_deg)
    robot = nominal_cycle(panda, r["cycle_deg"], float(r["start_s"]))
    frame = RobotFrame.of(cell)
    # Separate streams for the pieces, so that the run's length (how much work follows the event) does not
    # change the rest of the motion: a shorter run is the start of the full one.
    rng, work_rng, after_rng, dress_rng = rng.spawn(4)
    where = _worker_place(w, frame, rng)
    stance0, yaw, facing, left = where.stance_m, where.yaw_rad, where.facing_xy, where.left_xy

    def place(p):
        return frame.point(p) + where.shift_m

    # When the hand arrives, and at what. The approach's duration does not depend on its direction (which
    # is set by where the hand rests before the event), so the time the hand leaves the work is known first.
    arrive = robot.cycle_start_s(int(a["cycle"])) + float(a["phase_s"])
    robot_point = robot.ee_m(arrive)[0] if a["target"] == "ee" else frame.point(np.asarray(a["point_m"], float))
    carry = _carry_pose(a)
    prepare_s = float(a["prepare_s"]) if float(a["start_distance_m"]) > 0 or carry is not None else 0.0
    dur, ramp = _approach_timing(a)
    t_approach = arrive - dur
    t_go = t_approach - prepare_s
    if t_go <= 0.0:
        raise ValueError(f"the event would start at {t_go:.2f} s, before the run: change approach.cycle/phase_s")

    work = dict(via_sd_m=m["via_sd_m"], move_scale=m["move_scale"], dwell_scale=m["dwell_scale"], transform=place)
    hand, rest = _work_until(cycle_path(m["cycle"], t_go, work_rng, **work), t_go)
    fallback = np.array([*(-facing), 0.0])
    u = _rotate_z(_horizontal_unit(rest - robot_point, fallback), np.deg2rad(float(a["azimuth_deg"])))
    target = robot_point + float(a["standoff_m"]) * u + np.array([0.0, 0.0, float(a["height_offset_m"])])
    box = robot_table_box(cell, table)
    stepper = _Stepper(body, str(w["posture"]), yaw, box["min_m"], box["max_m"], float(w["reach_m"]),
                       float(w["table_clearance_m"]))
    if carry is not None:  # the hand is brought to the carry pose, then the worker walks in with it
        carry_xy = carry[0] * facing + carry[1] * left
        target[2] = carry[2] + float(a["height_offset_m"])
        start = np.array([*(stance0[:2] + carry_xy), carry[2]])
        stance_start = stance0.copy()
        stance_at = stepper.carrying(stance_start, target, carry_xy)
    else:
        start = target + (float(a["start_distance_m"]) - float(a["standoff_m"])) * u if prepare_s else rest
        stance_start = stepper.stance_for(stance0, start)
        stance_at = stepper.stance_for(stance_start, target)

    stance = _Segments()
    stance.add(0.0, t_go, stance0, stance0)
    if prepare_s:
        hand.add(t_go, prepare_s, rest, start)
        stance.add(t_go, prepare_s, stance0, stance_start)
    hand.add(t_approach, dur, start, target, ramp)
    stance.add(t_approach, dur, stance_start, stance_at, ramp)
    leave = arrive + float(a["dwell_s"])
    hand.add(arrive, float(a["dwell_s"]), target, target)
    stance.add(arrive, float(a["dwell_s"]), stance_at, stance_at)
    back = leave + float(a["withdraw_s"])
    # A run shorter than the event is the start of the full one: the motion is built to the event's end.
    horizon = max(duration_s, back) + 1.0
    after = cycle_path(m["cycle"], horizon - back, after_rng, **work)
    hand.add(leave, float(a["withdraw_s"]), target, after.p0[0])
    stance.add(leave, float(a["withdraw_s"]), stance_at, stance0)
    hand.extend(after, back)
    stance.add(back, horizon - back, stance0, stance0)

    motion = dressed_motion(w, m, dress_rng, hand.path(), stance0, yaw, room_lo, room_hi, stance=stance.path())
    silent = _dropout(scn["dropout"], motion, robot, t_approach, arrive, float(r["hand_radius_m"]))
    event = NearFieldEvent(
        go_s=t_go, approach_s=t_approach, arrive_s=arrive, leave_s=leave, back_s=back,
        robot_point_m=tuple(map(float, robot_point)), target_m=tuple(map(float, target)),
        approach_from_m=tuple(map(float, start)), stance_from_m=tuple(map(float, stance_start)),
        stance_at_target_m=tuple(map(float, stance_at)),
        cruise_speed_mps=float(a["speed_mps"]) if float(a["speed_mps"]) > 0 else None, silent=silent)
    return motion, robot, event


def _dropout(d: Mapping[str, Any], motion: WorkerMotion, robot: NominalCycle, t_from: float, t_to: float,
             hand_radius_m: float) -> tuple[dict[str, float], ...]:
    """The tag's scripted silence: `duration_s` from the first instant of the approach at which the true hand
    is `at_separation_m` or closer to the nominal arm (from the closest instant if it never gets that close)."""
    length = float(d["duration_s"])
    if length <= 0.0:
        return ()
    t = np.arange(t_from, t_to, 1.0 / SEPARATION_SCAN_HZ)
    sep = robot.separation_m(t, motion.tag(t), hand_radius_m)
    near = np.flatnonzero(sep <= float(d["at_separation_m"]))
    start = float(t[near[0]] if len(near) else t[int(np.argmin(sep))])
    return ({"start_s": round(start, 6), "duration_s": length},)
