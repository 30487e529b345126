"""Per-stage timing of the 1 kHz safety tick (a benchmark, never a test): ``bench_stages(n)``.

Stages (per-call wall durations in ns, time.perf_counter_ns): ``separation_capsules`` (kinematics + Jacobians
+ 13 capsule distances), ``separation_meshes`` (the same against the visual meshes), ``speed_scale`` (Ruckig
stop simulation, S_p, braking fit, the largest speed S_p allows and the largest a slow-down keeps it for),
``trajectory_step`` (player step at a changing scale) and ``tick_monitor`` (one whole tick:
``TrajectoryPlayer.outlook`` + ``SafetyMonitor.tick`` + ``TrajectoryPlayer.step``). Inputs are seeded and
follow a real trajectory, so branches are the ones a run takes. Run: ``python -m robot_bridge.bench``.
"""

from __future__ import annotations

import time

import numpy as np

from .monitor import MonitorParams, SafetyMonitor
from .panda_model import load_panda
from .records import HandObservation, JointState
from .separation import SeparationQuery
from .ssm import SsmParams, fit_braking, max_scale, protective_distance_m, ramp_feasible_scale
from .stopping import StopPlanner
from .trajectory import PlayerParams, TrajectoryPlayer, scale_limits

STAGES = ("separation_capsules", "separation_meshes", "speed_scale", "trajectory_step", "tick_monitor")


def _inputs(panda, n: int, seed: int = 0):
    """n robot states along a played trajectory and n hand positions 0.6-2 m in front of the robot."""
    rng = np.random.default_rng(seed)
    wp = [panda.q_ready, panda.q_ready + np.array([1.2, 0.3, -0.5, 0.5, 0.8, 0.4, 1.0]), panda.q_ready]
    player = TrajectoryPlayer(panda, wp)
    states = []
    for k in range(n):
        cmd = player.step(k * 1_000_000, 1.0)
        if cmd.mode == "done":
            player = TrajectoryPlayer(panda, wp)
        states.append((cmd.q_rad, cmd.dq_radps, cmd.ddq_radps2, player.nominal_velocity_radps()))
    r = rng.uniform(0.6, 2.0, n)
    ang = rng.uniform(-1.2, 1.2, n)
    hands = np.stack([r * np.cos(ang), r * np.sin(ang), rng.uniform(0.2, 1.2, n)], axis=1)
    return states, hands, wp


def _time(fn, args_list) -> list[int]:
    out = []
    clock = time.perf_counter_ns
    for args in args_list:
        t0 = clock()
        fn(*args)
        out.append(clock() - t0)
    return out


def bench_stages(n: int = 2000) -> dict[str, list[int]]:
    """Per-call durations in nanoseconds for each stage in ``STAGES`` (n calls each, after a warm-up)."""
    panda = load_panda()
    states, hands, wp = _inputs(panda, n + 50)
    cov = np.eye(3) * 0.05**2
    caps, meshes = SeparationQuery(panda, geometry="capsules"), SeparationQuery(panda, geometry="meshes")
    stops, ssm, ramp = StopPlanner(panda), SsmParams(), scale_limits(panda, PlayerParams())
    sep_args = [(s[0], h) for s, h in zip(states, hands)]
    closest = [caps.compute(q, h) for q, h in sep_args]

    def speed_scale(q, dq, ddq, dq_nom, c):
        stop = stops.simulate(q, dq, ddq)
        v_r = float(c.approach_row @ dq)
        s_s = max(0.0, float(c.approach_row @ stop.travel_rad))
        protective_distance_m(v_r, stop.duration_s, s_s, 0.2, ssm)
        speed, n = float(np.linalg.norm(dq)) or 1.0, float(np.linalg.norm(dq_nom)) or 1.0
        braking = fit_braking(speed, stop.duration_s, max(0.0, float(stop.travel_rad @ dq) / speed)).per_scale(n)
        w = max(float(c.approach_row @ dq_nom), 0.0)
        s_max = max_scale(c.distance_m, 0.2, braking, w, ssm)
        s_slow = ramp_feasible_scale(c.distance_m, 0.2, braking, w, ramp.sd_max, 0.005, ssm)
        return min(s_max, s_slow)

    player = TrajectoryPlayer(panda, wp)
    rng = np.random.default_rng(1)
    scales = np.clip(np.cumsum(rng.normal(0, 0.05, n + 50)) + 0.7, 0.0, 1.0)  # wandering, sometimes 0
    step_args = [(k * 1_000_000, float(s)) for k, s in enumerate(scales)]

    monitor = SafetyMonitor(panda, params=MonitorParams(resume_hold_ns=0))
    # Long enough (many segments) that the player is still playing at the last tick, not idling in "done".
    tick_player = TrajectoryPlayer(panda, [wp[0], wp[1]] * (n // 1000 + 3) + [wp[0]])
    t_state = {"k": 0}

    def tick(h):
        k = t_state["k"] = t_state["k"] + 1
        t = k * 1_000_000
        q, dq, ddq, _ = states[k % len(states)]
        decision, _ = monitor.tick(t, HandObservation(t, h, cov), JointState(t, q, dq, ddq), tick_player.outlook())
        tick_player.step(t, decision)

    out = {
        "separation_capsules": _time(caps.compute, sep_args),
        "separation_meshes": _time(meshes.compute, sep_args),
        "speed_scale": _time(speed_scale, [(*s, c) for s, c in zip(states, closest)]),
        "trajectory_step": _time(player.step, step_args),
        "tick_monitor": _time(tick, [(h,) for h in hands]),
    }
    return {k: v[50:] for k, v in out.items()}  # drop the warm-up (first calls allocate and fill caches)


def main() -> None:
    res = bench_stages()
    for name in STAGES:
        us = np.asarray(res[name]) / 1000.0
        print(f"{name:22s} median {np.median(us):8.2f} us  p99 {np.percentile(us, 99):8.2f} us  "
              f"max {us.max():8.2f} us  n {len(us)}")
    ratio = np.median(res["separation_meshes"]) / np.median(res["separation_capsules"])
    print(f"meshes / capsules (median): {ratio:.1f}x")


if __name__ == "__main__":
    main()
