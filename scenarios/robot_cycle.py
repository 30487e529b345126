"""The Panda's work cycle as the cell runtime plays it when nothing slows it: where the end effector and the
links are at any time of a near-field run, so the worker's hand can be aimed at them and the links can
block UWB rays.

`hrc-localizer run` plays a robot program (a waypoint cycle, repeated) with robot_bridge's `TrajectoryPlayer`
at the safety monitor's speed scale, a fresh player for every cycle. Here the same player runs at scale 1
from `start_s`, the time the monitor first lets the arm move: the *nominal* motion. In a run the monitor
slows and stops the arm as the hand comes near, so from then on the real arm lags this one; the hand's
targets are where the arm would have been, which is what a worker who times a hand-over to the cycle aims at.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from scenarios.los import segment_segment_distance
from scenarios.world import ROBOT

STEP_NS = 1_000_000  # the runtime's 1 kHz monitor period: the player is stepped exactly as there
SAMPLE_HZ = 100.0    # kept at 100 Hz; linear interpolation between samples is < 1 mm off
_NS = 1_000_000_000


@dataclass(frozen=True, eq=False)
class NominalCycle:
    """The arm's nominal motion (world frame, m, s): it rests at the cycle's first waypoint until start_s,
    then repeats one cycle of cycle_s seconds (each cycle a fresh player from rest, as in the runtime).

    cycle_t_s (C,), cycle_q_rad (C, 7): one cycle sampled at SAMPLE_HZ from its start; cycle_ee_m (C, 3) the
    end effector (TCP) and cycle_caps_a/b (C, M, 3) the axis end points of the M link capsules (radius (M,))
    at those samples. Positions between samples are interpolated linearly (< 1 mm off at 100 Hz).
    """

    cycle_t_s: np.ndarray
    cycle_q_rad: np.ndarray
    cycle_ee_m: np.ndarray
    cycle_caps_a: np.ndarray
    cycle_caps_b: np.ndarray
    radius: np.ndarray
    start_s: float
    cycle_s: float

    def _lerp(self, table: np.ndarray, t_s) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_s, float))
        u = np.where(t < self.start_s, 0.0, np.mod(t - self.start_s, self.cycle_s))
        i = np.clip(np.searchsorted(self.cycle_t_s, u, side="right") - 1, 0, len(self.cycle_t_s) - 2)
        f = np.clip((u - self.cycle_t_s[i]) / (self.cycle_t_s[i + 1] - self.cycle_t_s[i]), 0.0, 1.0)
        f = f.reshape((-1,) + (1,) * (table.ndim - 1))
        return table[i] + f * (table[i + 1] - table[i])

    def q(self, t_s) -> np.ndarray:
        """(T, 7) joint angles at run times t_s (T,)."""
        return self._lerp(self.cycle_q_rad, t_s)

    def ee_m(self, t_s) -> np.ndarray:
        """(T, 3) end-effector (TCP, `panda_hand_tcp`) positions."""
        return self._lerp(self.cycle_ee_m, t_s)

    def capsules(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(a, b (T, M, 3) axis end points, radius (M,), kind (M,) = ROBOT) of every link capsule."""
        return (self._lerp(self.cycle_caps_a, t_s), self._lerp(self.cycle_caps_b, t_s), self.radius,
                np.full(len(self.radius), ROBOT))

    def separation_m(self, t_s, hand_m: np.ndarray, hand_radius_m: float) -> np.ndarray:
        """(T,) distance from a hand sphere (centre hand_m (T, 3), radius hand_radius_m) to the nearest link
        capsule surface: what the runtime's summary calls the separation, for the nominal arm."""
        a, b, radius, _ = self.capsules(t_s)
        p = np.asarray(hand_m, float)[:, None, :]
        d = segment_segment_distance(p, p, a, b) - radius[None, :]
        return d.min(axis=1) - hand_radius_m

    def cycle_start_s(self, index: int) -> float:
        """Run time at which nominal cycle `index` (0, 1, ...) starts."""
        return self.start_s + index * self.cycle_s


def nominal_cycle(panda, cycle_deg, start_s: float) -> NominalCycle:
    """The nominal motion of `panda` repeating `cycle_deg` ((N, 7) degrees; first == last) from start_s (s).
    Cached: every run of a campaign in one process shares it."""
    key = tuple(tuple(float(v) for v in row) for row in np.asarray(cycle_deg, float))
    if not start_s >= 0.0:
        raise ValueError(f"robot.start_s must be >= 0, got {start_s}")
    return _nominal_cycle(panda, key, float(start_s))


@functools.lru_cache(maxsize=8)
def _nominal_cycle(panda, cycle_key, start_s: float) -> NominalCycle:
    from robot_bridge.trajectory import TrajectoryPlayer
    from scenarios.arm import ArmKinematics

    cycle = np.deg2rad(np.array(cycle_key, float))
    if cycle.ndim != 2 or cycle.shape[1] != 7 or len(cycle) < 2:
        raise ValueError("robot.cycle_deg must be at least two waypoints of 7 joint angles")
    if not np.allclose(cycle[0], cycle[-1]):
        raise ValueError("robot.cycle_deg must end where it starts (the runtime repeats it)")
    player = TrajectoryPlayer(panda, cycle)
    every = int(round(_NS / SAMPLE_HZ)) // STEP_NS
    t, rows, times = 0, [], []
    while True:
        cmd = player.step(t, 1.0)
        if t // STEP_NS % every == 0 or cmd.mode == "done":
            times.append(t / _NS)
            rows.append(np.asarray(cmd.q_rad, float))
        if cmd.mode == "done":
            break
        t += STEP_NS
        if t > CYCLE_LIMIT_NS:
            raise ValueError("the robot cycle does not finish")
    cycle_q = np.array(rows)
    kin = ArmKinematics(panda, exclude_links=frozenset())  # the worker's tag: every link can block it
    ee = kin.tcp(cycle_q)[0]
    a, b = kin.capsules(cycle_q)
    arrays = [np.array(times), cycle_q, ee, a, b, kin.radius.copy()]
    for arr in arrays:
        arr.setflags(write=False)
    return NominalCycle(*arrays, start_s=start_s, cycle_s=t / _NS)


CYCLE_LIMIT_NS = 600 * _NS  # a cycle longer than 10 minutes is a data error
