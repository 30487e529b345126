"""The safety summary of a run (`run --summary S.json`, docs/formats.md section 5.6).

Contract keys:
    violations        monitor ticks at which the robot was moving (max |dq| > MOVING_RADPS) and the TRUE hand
                      (simulator truth, interpolated to the tick) was closer to some robot capsule than the
                      protective distance S_p for the robot's actual state with no position uncertainty
                      (Z_d = 0: v_h (T_r + T_s) + v_r T_r + S_s + C + Z_r), v_r and S_s those of that capsule's
                      closest point (a capsule farther away may approach faster than the closest one). A
                      robot at rest cannot violate SSM.
                      null for the arm scenarios (the tag rides on the robot: there is no human).
    min_separation_m  minimum true hand-sphere-to-capsule distance over the run (null for arm scenarios)
    contacts          monitor ticks with the robot moving and the true hand sphere touching a capsule (<= 0 m)
    min_margin_m      smallest true distance minus the true S_p (Z_d = 0), over the capsules and the ticks with
                      the robot moving within 2.5 m of the hand: negative = a violation; null when the arm
                      never moved there
    scaled_fraction   fraction of monitor ticks with 0 < scale < 1
    stopped_fraction  fraction of monitor ticks with scale == 0
    task_time_ratio   time to complete the robot's work with the human present / without: (end time of
                      the last completed cycle) / (completed cycles x nominal cycle time at scale 1); null
                      when no cycle completed: then `task_time_ratio_lower_bound` = (run time + the nominal
                      time of the cycle still ahead) / nominal cycle time: the first cycle cannot end before
                      the run's end plus the path after the segment the arm is on, at full speed
                      (`programs.cycle_time_left_s`), so the ratio is at least that
    deadline_misses   missed 1 kHz + 20 Hz deadlines (skipped ticks); per loop in `deadline_misses_by_loop`
    tick_p99_us       p99 wall time of one whole 20 Hz localisation tick including logging (us)
Additions: per-reason scale fractions, estimate accuracy against truth, monitor tick p99, speed-up over
real time, realtime lateness, robot faults, cycles, and the stops:
    stops             stop events: the monitor's decision went from a positive scale to 0 (starting at 0 is
                      not one); `stops_by_reason` counts them by the decision's reason
    nuisance_stops    stops whose cause was not the separation (the reason is not one of `SSM_REASONS`: the
                      hand input was stale, lost, invalid, the robot state was, ...) while the TRUE hand was
                      outside the true protective distance of every capsule (as for `violations`, Z_d = 0) at
                      the stop: the truth did not ask for it. null without truth (arm scenarios)
                      (separation stops that a grown Z_d asked for are not counted: compare the stops of a
                      run with input faults against the same run without)
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

from hrc_localizer.runtime.programs import cycle_time_left_s

MOVING_RADPS = 1e-3
BOUND_M = 2.5  # no S_p with the Panda's limits exceeds this: skip the stop simulation beyond it
SSM_REASONS = ("separation_violated", "ssm_stop", "ssm_speed_limit")  # stops the separation itself asked for


def _pct(x, q) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.percentile(x, q)) if len(x) else None


def _interp_truth(t_ns: np.ndarray, truth_t: np.ndarray, truth_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Truth interpolated to `t_ns` and a mask of times inside the truth's span."""
    inside = (t_ns >= truth_t[0]) & (t_ns <= truth_t[-1])
    p = np.stack([np.interp(t_ns, truth_t, truth_p[:, i]) for i in range(3)], axis=1)
    return p, inside


class _TrueSeparation:
    """The true hand against the robot's actual state: distance and S_p with no position uncertainty."""

    def __init__(self, panda, ssm, monitor_params) -> None:
        from robot_bridge.separation import SeparationQuery
        from robot_bridge.stopping import StopPlanner

        self.ssm = ssm
        self.query = SeparationQuery(panda, monitor_params.hand_radius_m, "capsules")
        self.stops = StopPlanner(panda)
        self.rho_m = _joint_reach_m(panda, self.query)
        self.object_joints = np.array(self.query.object_joints)  # the joint (0 = base) that moves each object

    def closest(self, q, hand):
        return self.query.compute(q, hand)

    def _stop_terms(self, stop) -> tuple[float, np.ndarray]:
        """(T_s s, joint travel (7,) rad) of a simulated stop; one that failed counts as 0.5 s, no travel."""
        return (stop.duration_s, stop.travel_rad) if stop.ok else (0.5, np.zeros(7))

    def _motionless_s_p_m(self, t_s):
        """S_p without the robot's motion (m) for stop time(s) t_s (s)."""
        from robot_bridge.ssm import static_distance_m

        p = self.ssm
        return p.v_h_mps * (p.t_react_s + t_s) + static_distance_m(0.0, p)

    def _joint_bounds_m(self, dq: np.ndarray, travel: np.ndarray) -> np.ndarray:
        """(..., 7) for a point moved by joints 1..J (entry J-1), an upper bound on the robot's motion in S_p:
        t_r sum_{j<=J} |dq_j| rho_j + sum_{j<=J} |travel_j| rho_j (m); per tick for (N, 7) inputs."""
        return np.cumsum((self.ssm.t_react_s * np.abs(dq) + np.abs(travel)) * self.rho_m, axis=-1)

    def margin_floor_m(self, dq: np.ndarray, stops) -> np.ndarray:
        """(N,) per tick, what the closest distance minus it bounds every capsule's margin from below: S_p
        with each joint's reach bound (`margin_m`'s first test), from the monitor's stop at the tick (`stops`,
        the trace's); inf where it made none (then no bound)."""
        floor = np.full(len(dq), math.inf)
        given = [i for i, s in enumerate(stops or ()) if s is not None]
        if not given:
            return floor
        terms = [self._stop_terms(stops[i]) for i in given]
        t_s = np.array([t for t, _ in terms])
        travel = np.array([tr for _, tr in terms]).reshape(-1, 7)
        floor[given] = self._motionless_s_p_m(t_s) + self._joint_bounds_m(dq[given], travel)[:, -1]
        return floor

    def margin_m(self, closest, q, dq, ddq, hand, stop=None, need_below_m: float = math.inf) -> float:
        """The smallest distance minus S_p (Z_d = 0) over the robot's capsules for the robot's state, where it
        is below `need_below_m` (above it, at least `need_below_m`). The closest pair first, its S_p exactly as
        before; then every other capsule within BOUND_M with its own approach speed and stop travel, unless a
        bound shows that it cannot come below: a point that joints 1..J move approaches at most at
        sum_{j<=J} |dq_j| rho_j and its stop travels at most sum_{j<=J} |travel_j| rho_j (rho_j: the farthest
        any robot point can be from joint j's origin). A stop that
        cannot be simulated counts as 0.5 s, no travel. `stop`: the monitor's simulation of the stop from this
        very state (the same Ruckig plan), if it made one."""
        from robot_bridge.ssm import protective_distance_m

        if stop is None:
            stop = self.stops.simulate(q, dq, ddq)
        t_s, travel = self._stop_terms(stop)
        row = closest.approach_row
        s_s = max(0.0, float(row @ travel))
        margin = closest.distance_m - protective_distance_m(float(row @ dq), t_s, s_s, 0.0, self.ssm)
        p = self.ssm
        base = self._motionless_s_p_m(t_s)
        per_joint = np.concatenate(([0.0], self._joint_bounds_m(dq, travel)))  # indexed by joint id (0: the base)
        limit = min(margin, need_below_m)
        if closest.distance_m - base - per_joint[-1] >= limit:  # every part is at least as far as the closest
            return margin
        reach = per_joint[self.object_joints]
        dist, nearest = self.query.distances(q, hand)
        others = (dist < BOUND_M) & (dist - base - reach < limit)
        others[nearest] = False
        if others.any():
            objects = np.flatnonzero(others)
            rows = self.query.approach_rows(objects)
            s_p = base + p.t_react_s * np.maximum(rows @ dq, 0.0) + np.maximum(rows @ travel, 0.0)
            margin = min(margin, float(np.min(dist[objects] - s_p)))
        return margin


def _joint_reach_m(panda, query) -> np.ndarray:
    """(7,) for each joint j, an upper bound on the distance from its origin to any point of the robot's
    geometry beyond it: the joint offsets from j on plus the farthest any capsule reaches from its joint."""
    model = panda.model
    offsets = [float(np.linalg.norm(model.jointPlacements[i].translation)) for i in range(1, model.njoints)]
    extent = 0.0
    for g in query.robot_objects():
        shape = g.geometry
        shape.computeLocalAABB()  # the shape lies within aabb_radius of its box's centre
        size = float(np.linalg.norm(shape.aabb_center)) + float(shape.aabb_radius)
        extent = max(extent, float(np.linalg.norm(g.placement.translation)) + size)
    return np.array([sum(offsets[j + 1:]) + extent for j in range(7)])


def true_safety(panda, ssm, monitor_params, t_ns, q, dq, ddq, truth_t, truth_p, stops=None) -> dict:
    """Violations and minimum true separation (see module doc). `stops`: per tick, the monitor's StopSim from
    that tick's state or None (the trace's `stop`); None simulates every stop here."""
    truth = _TrueSeparation(panda, ssm, monitor_params)
    hand, inside = _interp_truth(t_ns, truth_t, truth_p)
    moving = np.abs(dq).max(axis=1) > MOVING_RADPS
    floor = truth.margin_floor_m(dq, stops)
    d_min, n_viol, first, margin, contacts = math.inf, 0, None, math.inf, 0
    worst = None
    for i in np.flatnonzero(inside):
        d = truth.query.distance_m(q[i], hand[i])
        if d < d_min:
            d_min = d
        if not moving[i]:
            continue
        contacts += d <= 0.0
        if d >= BOUND_M:
            continue
        # exact below the run's smallest margin so far, or 0 (a violation)
        need = max(margin, 0.0)
        if d - floor[i] >= need:  # no capsule's margin is below it (margin_m's first bound, per tick)
            continue
        m = truth.margin_m(truth.closest(q[i], hand[i]), q[i], dq[i], ddq[i], hand[i],
                           None if stops is None else stops[i], need_below_m=need)
        margin = min(margin, m)
        if m < 0.0:
            n_viol += 1
            if first is None:
                first = int(t_ns[i])
            if worst is None or -m > worst[1]:
                worst = (int(t_ns[i]), -m)
    return {"violations": n_viol, "min_separation_m": None if not math.isfinite(d_min) else float(d_min),
            "first_violation_t_s": None if first is None else first / 1e9,
            "worst_violation": None if worst is None else {"t_s": worst[0] / 1e9, "shortfall_m": worst[1]},
            "contacts": contacts, "min_margin_m": None if not math.isfinite(margin) else float(margin),
            "moving_fraction": float(moving.mean()) if len(moving) else 0.0}


def stop_counts(stops, *, panda=None, ssm=None, monitor_params=None, t_ns=None, q=None, dq=None, ddq=None,
                truth_t=None, truth_p=None) -> dict:
    """`stops`, `stops_by_reason` and `nuisance_stops` (see module doc) of the monitor's stop events
    (`StopEvent(t_ns, reason)`); nuisance_stops needs the trace and truth (None without truth)."""
    by_reason = Counter(e.reason for e in stops)
    out = {"stops": len(stops), "stops_by_reason": dict(sorted(by_reason.items())), "nuisance_stops": None}
    if truth_t is None or not len(truth_t):
        return out
    truth = _TrueSeparation(panda, ssm, monitor_params)
    nuisance = 0
    for e in stops:
        if e.reason in SSM_REASONS:
            continue
        i = int(np.searchsorted(t_ns, e.t_ns))
        if i >= len(t_ns) or t_ns[i] != e.t_ns or not truth_t[0] <= e.t_ns <= truth_t[-1]:
            continue  # a stop outside the truth cannot be judged
        hand, _ = _interp_truth(np.array([e.t_ns]), truth_t, truth_p)
        c = truth.closest(q[i], hand[0])
        if c.distance_m >= BOUND_M or truth.margin_m(c, q[i], dq[i], ddq[i], hand[0], need_below_m=0.0) >= 0.0:
            nuisance += 1
    out["nuisance_stops"] = nuisance
    return out


def accuracy(est_t, est_p, est_status, truth_t, truth_p, skip_s: float = 1.0) -> dict:
    """3D error of the estimates against interpolated truth (ticks with a finite estimate, after skip_s)."""
    est_t = np.asarray(est_t, dtype=np.int64)
    p = np.asarray(est_p, dtype=float).reshape(-1, 3)
    st = Counter(est_status)
    statuses = {"hand_status_fractions": {k: v / max(len(est_status), 1) for k, v in sorted(st.items())}}
    if not len(est_t):
        return {}
    if not len(truth_t):  # a live run: no error to score, but the statuses are known
        return statuses
    tp, inside = _interp_truth(est_t, truth_t, truth_p)
    ok = inside & np.isfinite(p).all(axis=1) & (est_t >= est_t[0] + skip_s * 1e9)
    err = np.linalg.norm(p[ok] - tp[ok], axis=1)
    return {"estimate_rmse_m": float(np.sqrt(np.mean(err ** 2))) if len(err) else None,
            "estimate_p95_m": _pct(err, 95), "estimate_max_m": float(err.max()) if len(err) else None,
            **statuses}


def summarize(trace, *, panda, monitor, program, nominal_cycle_s: float | None, scripted: bool,
              meta: dict, robot_faults: int = 0) -> dict:
    """The summary dict of one run (see module doc)."""
    s = np.asarray(trace.scale, dtype=float)
    n = max(len(s), 1)
    reasons = Counter(trace.reason)
    out: dict = dict(meta)
    truth_t = np.asarray(trace.truth_t_ns, dtype=np.int64)
    truth_p = np.asarray(trace.truth_p, dtype=float).reshape(-1, 3)
    t_ns = np.asarray(trace.t_ns, dtype=np.int64)
    if scripted or not len(truth_t):
        out.update({"violations": None, "min_separation_m": None,
                    "safety_note": "arm scenario: the tag rides on the end effector, there is no human; the monitor's "
                                   "scale is computed and recorded but not applied" if scripted else "no truth"})
        out.update(stop_counts(monitor.stops))
    else:
        zeros = np.zeros((len(t_ns), 7))
        ddq = np.array([z if z is not None else np.zeros(7) for z in trace.ddq]) if trace.ddq else zeros
        q, dq = np.asarray(trace.q), np.asarray(trace.dq)
        stops = trace.stop if len(trace.stop) == len(t_ns) else None
        out.update(true_safety(panda, monitor.ssm, monitor.params, t_ns, q, dq, ddq, truth_t, truth_p, stops))
        out.update(stop_counts(monitor.stops, panda=panda, ssm=monitor.ssm, monitor_params=monitor.params, t_ns=t_ns,
                               q=q, dq=dq, ddq=ddq, truth_t=truth_t, truth_p=truth_p))
    out["scaled_fraction"] = float(np.mean((s > 0) & (s < 1))) if len(s) else 0.0
    out["stopped_fraction"] = float(np.mean(s <= 0)) if len(s) else 0.0
    out["clear_fraction"] = float(np.mean(s >= 1)) if len(s) else 0.0
    out["mean_scale"] = float(s.mean()) if len(s) else 0.0
    out["scale_reasons"] = {k: v / n for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])}
    loop_s = trace.loop_ns / 1e9
    if program is not None and nominal_cycle_s:
        done = program.cycles_done
        out["cycles_completed"] = done
        out["nominal_cycle_s"] = nominal_cycle_s
        if done:
            out["task_time_ratio"] = (program.cycle_end_ns[-1] / 1e9) / (done * nominal_cycle_s)
        else:
            out["task_time_ratio"] = None
            left_s = cycle_time_left_s(panda, program.cycle_rad, np.asarray(trace.q))
            out["task_time_ratio_lower_bound"] = (loop_s + left_s) / nominal_cycle_s
    else:
        out["task_time_ratio"] = None
    out["deadline_misses"] = int(sum(trace.misses.values()))
    out["deadline_misses_by_loop"] = dict(trace.misses)
    n_mon = trace.loop_ns // 1_000_000
    out["missed_monitor_fraction"] = trace.misses["monitor"] / n_mon if n_mon else 0.0
    out["tick_p99_us"] = None if not trace.localizer_tick_ns else _pct(trace.localizer_tick_ns, 99) / 1e3
    out["tick_median_us"] = None if not trace.localizer_tick_ns else _pct(trace.localizer_tick_ns, 50) / 1e3
    out["monitor_tick_p99_us"] = None if not trace.monitor_tick_ns else _pct(trace.monitor_tick_ns, 99) / 1e3
    out["scene_p99_us"] = None if not trace.scene_ns else _pct(trace.scene_ns, 99) / 1e3
    if trace.lateness_ns:
        out["lateness_us"] = {"p50": _pct(trace.lateness_ns, 50) / 1e3, "p99": _pct(trace.lateness_ns, 99) / 1e3,
                              "max": max(trace.lateness_ns) / 1e3}
    out["loop_s"] = loop_s
    out["wall_s"] = trace.wall_s
    out["speedup_vs_realtime"] = loop_s / trace.wall_s if trace.wall_s > 0 else None
    out["robot_faults"] = robot_faults
    out.update(accuracy(trace.est_t_ns, trace.est_p, trace.est_status, truth_t, truth_p))
    return out
