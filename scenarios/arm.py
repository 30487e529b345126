"""The robot-arm scenarios: the tag on the Panda's end effector (paper Sec. IV-B, Fig. 8).

Joint-space trajectories through the scenario's joint waypoints are generated with Ruckig (community
version: one time-optimal segment per pair of waypoints, at rest at each waypoint) under a stated
fraction of the Panda's libfranka limits; forward kinematics of robot_bridge's Panda model turns them
into the tag (TCP) pose. The Panda's own links (except the hand that carries the tag) are
occluders (kind ROBOT) for the line-of-sight test.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from scenarios.world import ROBOT, Placement

# The tag module is strapped to the hand: its own flange, hand and fingers cannot block it.
TAG_MOUNT_LINKS = frozenset({"panda_link7", "panda_hand", "panda_leftfinger", "panda_rightfinger"})


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A chain of Ruckig segments: segment i starts at t0[i] (s). Between segments the arm rests."""

    t0: np.ndarray
    segments: tuple
    q_rest: np.ndarray  # (S + 1, 7) waypoint joint angles: the pose before segment i is q_rest[i]

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, ddq) each (T, 7) at times t_s (rad, rad/s, rad/s^2)."""
        t_s = np.asarray(t_s, float)
        q = np.empty((len(t_s), 7)); dq = np.zeros_like(q); ddq = np.zeros_like(q)
        idx = np.searchsorted(self.t0, t_s, side="right") - 1
        for n, (t, i) in enumerate(zip(t_s.tolist(), idx.tolist())):
            if i < 0:
                q[n] = self.q_rest[0]
                continue
            traj = self.segments[i]
            tau = t - self.t0[i]
            if tau >= traj.duration:
                q[n] = self.q_rest[i + 1]
                continue
            p, v, a = traj.at_time(tau)
            q[n], dq[n], ddq[n] = p, v, a
        return q, dq, ddq


def plan_joint_trajectory(waypoints_rad: np.ndarray, duration_s: float, v_max: np.ndarray, a_max: np.ndarray,
                          j_max: np.ndarray, dwell_s: float, start_s: float) -> JointTrajectory:
    """Visit `waypoints_rad` (N, 7) cyclically, resting `dwell_s` at each, from t = start_s until
    `duration_s` is covered. Each segment is Ruckig's time-optimal jerk-limited motion under the given
    limits (rad/s, rad/s^2, rad/s^3), phase-synchronised so the arm moves along a straight joint-space line."""
    import ruckig

    otg = ruckig.Ruckig(7)
    inp = ruckig.InputParameter(7)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(v_max), list(a_max), list(j_max)
    inp.synchronization = ruckig.Synchronization.Phase
    t = start_s
    q = waypoints_rad[0]
    t0, segs, rest = [], [], [q]
    k = 1
    while t < duration_s:
        target = waypoints_rad[k % len(waypoints_rad)]
        k += 1
        inp.current_position, inp.target_position = list(q), list(target)
        inp.current_velocity = inp.current_acceleration = [0.0] * 7
        inp.target_velocity = inp.target_acceleration = [0.0] * 7
        traj = ruckig.Trajectory(7)
        result = otg.calculate(inp, traj)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise ValueError(f"Ruckig could not plan the segment to waypoint {k - 1}: {result}")
        t0.append(t); segs.append(traj); rest.append(target)
        t += traj.duration + dwell_s
        q = target
    return JointTrajectory(np.array(t0), tuple(segs), np.array(rest))


class ArmKinematics:
    """Forward kinematics of robot_bridge's Panda for many joint vectors: TCP pose and link capsules.
    `exclude_links`: links whose capsules are not occluders (by default the ones that carry the tag)."""

    def __init__(self, panda, exclude_links: frozenset[str] = TAG_MOUNT_LINKS) -> None:
        import pinocchio as pin

        self._pin = pin
        self.panda = panda
        self._data = panda.model.createData()  # own scratch data: PandaModel's is not ours to share
        self._gdata = pin.GeometryData(panda.capsules)
        self.occluders = [i for i, link in enumerate(panda.capsule_links) if link not in exclude_links]
        geoms = panda.capsules.geometryObjects
        self.radius = np.array([geoms[i].geometry.radius for i in self.occluders])
        self.half_length = np.array([geoms[i].geometry.halfLength for i in self.occluders])

    def tcp(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (T, 3) m, rotations (T, 3, 3)) of the TCP frame (the tag) at joint angles q (T, 7)."""
        pin, m, d, f = self._pin, self.panda.model, self._data, self.panda.ee_frame_id
        pos = np.empty((len(q), 3)); rot = np.empty((len(q), 3, 3))
        for n, qn in enumerate(q):
            pin.framesForwardKinematics(m, d, qn)
            pos[n] = d.oMf[f].translation
            rot[n] = d.oMf[f].rotation
        return pos, rot

    def capsules(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axis end points (T, M, 3) each of the occluding link capsules at joint angles q (T, 7)."""
        pin, m, d, g, gd = self._pin, self.panda.model, self._data, self.panda.capsules, self._gdata
        a = np.empty((len(q), len(self.occluders), 3)); b = np.empty_like(a)
        for n, qn in enumerate(q):
            pin.forwardKinematics(m, d, qn)
            pin.updateGeometryPlacements(m, d, g, gd)
            for j, i in enumerate(self.occluders):
                M = gd.oMg[i]
                axis = M.rotation[:, 2] * self.half_length[j]
                a[n, j] = M.translation - axis
                b[n, j] = M.translation + axis
        return a, b


class _ArmMotion:
    def __init__(self, traj: JointTrajectory, kin: ArmKinematics):
        self.traj, self.kin = traj, kin

    def tag(self, t):
        return self.kin.tcp(self.traj.sample(t)[0])[0]

    def rotation(self, t):
        return Rotation.from_matrix(self.kin.tcp(self.traj.sample(t)[0])[1])

    def capsules(self, t):
        a, b = self.kin.capsules(self.traj.sample(t)[0])
        return a, b, self.kin.radius, np.full(len(self.kin.radius), ROBOT)


def arm_motion(scn: Mapping[str, Any], duration_s: float, cell, rng: np.random.Generator, room_lo, room_hi):
    """(motion, placement, (t_s, q)) of an arm scenario: the Panda at the cell's robot base pose."""
    from robot_bridge.panda_model import load_panda

    panda = load_panda(cell.robot_base_position_m, cell.robot_base_rpy_deg)
    a = scn["arm"]
    wp = np.deg2rad(np.array(a["waypoints_deg"], float))
    if wp.ndim != 2 or wp.shape[1] != 7:
        raise ValueError("arm.waypoints_deg must be a list of 7-joint waypoints")
    if np.any(wp < panda.q_min) or np.any(wp > panda.q_max):
        raise ValueError("an arm waypoint lies outside the Panda's joint limits")
    # The robot repeats its program exactly; only when the recording started relative to it varies.
    start = float(rng.uniform(*a["start_delay_s"]))
    traj = plan_joint_trajectory(wp, duration_s + 1.0, panda.v_max * a["velocity_fraction"],
                                 panda.a_max * a["acceleration_fraction"], panda.j_max * a["jerk_fraction"],
                                 float(a["dwell_s"]), start)
    kin = ArmKinematics(panda)
    t_j = np.arange(0.0, duration_s, 1.0 / float(a["joint_log_hz"]))
    q = traj.sample(t_j)[0]
    lo, hi = cell.room_box()
    identity = Placement(tuple((lo[:2] + hi[:2]) / 2), tuple((lo[:2] + hi[:2]) / 2), 1.0)
    return _ArmMotion(traj, kin), identity, (t_j, q)
