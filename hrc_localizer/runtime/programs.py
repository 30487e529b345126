"""Robot programs for `run`: which joint motion the Panda performs in each scenario.

Two kinds (data in `runtime/data/robot_programs.toml`):

* a waypoint cycle (`pick_and_place`), played by robot_bridge's `TrajectoryPlayer` at the safety
  monitor's speed scale and repeated until the run ends (`CyclicProgram`);
* `scenario`: the arm scenarios' own joint trajectory (the tag rides on the end effector), played
  open-loop by `ScriptedPanda` (a robot port) at the loop's time; there is no human, so the monitor's scale
  is computed and recorded but not applied (the summary says so).
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data" / "robot_programs.toml"


@dataclass(frozen=True, eq=False)
class Program:
    """name; kind "cycle" or "scenario"; cycle_rad (N, 7) for cycles (None for "scenario")."""

    name: str
    kind: str
    cycle_rad: np.ndarray | None
    description: str = ""


def load_programs(path: Path = DATA) -> tuple[dict[str, Program], dict[str, str]]:
    """(program name -> Program, scenario name -> program name)."""
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    progs = {"scenario": Program("scenario", "scenario", None, "the scenario's own joint trajectory (open loop)")}
    for name, t in doc.get("programs", {}).items():
        cyc = np.deg2rad(np.asarray(t["cycle_deg"], dtype=float))
        if cyc.ndim != 2 or cyc.shape[1] != 7 or len(cyc) < 2:
            raise ValueError(f"{path}: programs.{name}.cycle_deg must be N >= 2 rows of 7 joint angles")
        progs[name] = Program(name, "cycle", cyc, t.get("description", ""))
    return progs, dict(doc.get("scenarios", {}))


def program_for(scenario: str) -> Program:
    progs, by_scn = load_programs()
    return progs[by_scn.get(scenario, "pick_and_place")]


# a robot this close to the cycle's first waypoint (rad, every joint) starts the cycle where it is
AT_WAYPOINT_TOL_RAD = 1e-3


class CyclicProgram:
    """Repeats a waypoint cycle with a fresh `TrajectoryPlayer` per cycle (each starts and ends at rest at
    the cycle's first/last waypoint, which must be the same pose). `cycles_done` counts completed cycles,
    `cycle_end_ns` their end times; `step(t_ns, decision)` is the player's step. `start_q_rad`: where a real
    robot stands when the run starts; away from the first waypoint, a lead-in (played at the monitor's scale
    like the rest) takes it there first, and is not counted as a cycle."""

    def __init__(self, panda, cycle_rad: np.ndarray, player_params=None, start_q_rad=None) -> None:
        from robot_bridge.trajectory import PlayerParams, TrajectoryPlayer
        if not np.allclose(cycle_rad[0], cycle_rad[-1]):
            raise ValueError("a repeated cycle must end where it starts")
        params = player_params or PlayerParams()
        self._make = lambda: TrajectoryPlayer(panda, cycle_rad, params)
        lead_in = start_q_rad is not None and np.max(np.abs(np.asarray(start_q_rad) - cycle_rad[0])) > AT_WAYPOINT_TOL_RAD
        self._leading_in = lead_in
        self.cycle_rad = cycle_rad
        self.player = TrajectoryPlayer(panda, np.stack([start_q_rad, cycle_rad[0]]), params) if lead_in else self._make()
        self.cycles_done = 0
        self.cycle_end_ns: list[int] = []

    def nominal_velocity_radps(self) -> np.ndarray:
        return self.player.nominal_velocity_radps()

    def outlook(self):
        """The player's `MotionOutlook`: what the arm can do next, for the safety monitor."""
        return self.player.outlook()

    def step(self, t_ns: int, decision):
        cmd = self.player.step(t_ns, decision)
        if cmd.mode == "done":
            if self._leading_in:
                self._leading_in = False
            else:
                self.cycles_done += 1
                self.cycle_end_ns.append(int(t_ns))
            last_scale = decision
            self.player = self._make()
            # the new player starts at rest where the old one ended; the first step keeps the heartbeat
            self.player.step(t_ns, last_scale)
        return cmd


_NOMINAL_TRACES: dict[tuple, tuple[float, np.ndarray]] = {}  # a run's summary asks twice, a campaign per run


def _nominal_trace(panda, cycle_rad: np.ndarray, period_ns: int, limit_s: float) -> tuple[float, np.ndarray]:
    """(time of one cycle at scale 1 from rest, s; the commanded joint positions of every tick (T, 7),
    read-only). Remembered by value: the player sees only the cycle and the joint limits."""
    from robot_bridge.trajectory import TrajectoryPlayer
    cycle = np.asarray(cycle_rad, dtype=float)
    key = (cycle.shape, cycle.tobytes(), int(period_ns), float(limit_s),
           *(np.asarray(a, dtype=float).tobytes() for a in (panda.q_min, panda.q_max, panda.v_max, panda.a_max,
                                                             panda.j_max)))
    if key in _NOMINAL_TRACES:
        return _NOMINAL_TRACES[key]
    p = TrajectoryPlayer(panda, cycle)
    t, q = 0, []
    while t < limit_s * 1e9:
        cmd = p.step(t, 1.0)
        q.append(cmd.q_rad)
        if cmd.mode == "done":
            trace = np.asarray(q)
            trace.setflags(write=False)
            if len(_NOMINAL_TRACES) >= 16:
                _NOMINAL_TRACES.pop(next(iter(_NOMINAL_TRACES)))
            _NOMINAL_TRACES[key] = (t / 1e9, trace)
            return _NOMINAL_TRACES[key]
        t += period_ns
    raise ValueError("cycle does not finish")


def nominal_cycle_s(panda, cycle_rad: np.ndarray, period_ns: int = 1_000_000, limit_s: float = 600.0) -> float:
    """Time of one cycle at scale 1 from rest (the "without human" task time), seconds."""
    return _nominal_trace(panda, cycle_rad, period_ns, limit_s)[0]


def _arrivals(cycle_rad: np.ndarray, q_rad: np.ndarray, tol_rad: float) -> list[int]:
    """The tick at which the joint trace q_rad (T, 7) first came within tol_rad (every joint) of each
    waypoint, in order (each after the one before it), for as many waypoints as it reached."""
    q = np.asarray(q_rad, dtype=float).reshape(-1, 7)
    out: list[int] = []
    for wp in cycle_rad:
        start = out[-1] if out else 0
        near = np.flatnonzero(np.abs(q[start:] - wp).max(axis=1) <= tol_rad)
        if not len(near):
            break
        out.append(start + int(near[0]))
    return out


def waypoints_reached(cycle_rad: np.ndarray, q_rad: np.ndarray, tol_rad: float = AT_WAYPOINT_TOL_RAD) -> int:
    """How many of the cycle's waypoints the joint trace q_rad (T, 7) reached, in order. The segments are
    rest to rest: the arm is at a waypoint only where a segment ends."""
    return len(_arrivals(cycle_rad, q_rad, tol_rad))


def nominal_departures_s(panda, cycle_rad: np.ndarray, period_ns: int = 1_000_000,
                         tol_rad: float = AT_WAYPOINT_TOL_RAD) -> list[float]:
    """When the cycle played at scale 1 leaves each waypoint (s: its last tick within tol_rad of it; the
    cycle's end for the last). The nominal time still ahead of an arm at waypoint k is at most
    nominal_cycle_s - departures[k]: what follows is the same path, at full speed from the start."""
    done_s, q = _nominal_trace(panda, cycle_rad, period_ns, 600.0)
    arrivals = _arrivals(cycle_rad, q, tol_rad)
    if len(arrivals) != len(cycle_rad):
        raise ValueError("the nominal cycle does not pass its own waypoints")
    out = []
    for k, first in enumerate(arrivals):
        away = np.flatnonzero(np.abs(q[first:] - cycle_rad[k]).max(axis=1) > tol_rad)
        out.append((first + int(away[0]) - 1) * period_ns / 1e9 if len(away) else done_s)
    return out


def cycle_time_left_s(panda, cycle_rad: np.ndarray, q_rad: np.ndarray, period_ns: int = 1_000_000) -> float:
    """A lower bound of the time (s) an arm that has not completed its first cycle still needs for it: the
    nominal time of the path after the end of the segment it is on (that segment counted as done as soon
    as its start waypoint is reached), played at scale 1. An arm that never reached the first waypoint (a
    lead-in) has the whole cycle ahead."""
    reached = waypoints_reached(cycle_rad, q_rad)
    if reached == 0:
        return nominal_cycle_s(panda, cycle_rad, period_ns)
    if reached >= len(cycle_rad):
        return 0.0
    departures = nominal_departures_s(panda, cycle_rad, period_ns)
    return max(0.0, departures[-1] - departures[reached])


class ScriptedPanda:
    """A robot port whose arm follows a recorded joint trajectory (t_s (J,), q_rad (J, 7)): linear
    interpolation of q, dq the segment slope, ddq 0. Commands are accepted and ignored: the arm
    scenarios' motion is the scenario's, not the monitor's. Time advances `cycle_ns` per command from `t0_ns`,
    as in robot_bridge's SimulatedPanda."""

    def __init__(self, t_s: np.ndarray, q_rad: np.ndarray, t0_ns: int = 0, cycle_ns: int = 1_000_000) -> None:
        self._t = np.asarray(t_s, dtype=float)
        self._q = np.asarray(q_rad, dtype=float)
        self._t_ns = int(t0_ns)
        self.cycle_ns = int(cycle_ns)
        self.faults: list[str] = []

    def read_state(self):
        from robot_bridge.records import JointState
        t = self._t_ns * 1e-9
        i = int(np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, len(self._t) - 2))
        dt = self._t[i + 1] - self._t[i]
        f = min(max((t - self._t[i]) / dt, 0.0), 1.0)
        q = self._q[i] + f * (self._q[i + 1] - self._q[i])
        dq = (self._q[i + 1] - self._q[i]) / dt if 0.0 < t < self._t[-1] else np.zeros(7)
        return JointState(self._t_ns, q, dq, np.zeros(7))

    def command(self, cmd) -> None:
        self._t_ns += self.cycle_ns
