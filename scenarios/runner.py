"""Run one scenario: motion -> geometry (true ranges, line of sight) -> measurement models -> records.

`simulate(name, seed, cell, **overrides)` is deterministic: the seed and the scenario name seed one
numpy SeedSequence whose children drive the motion, UWB, barometers, IMU and timestamps separately
(changing, say, an IMU parameter does not change the worker's motion).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorRecord, TruthSample
from scenarios import config
from scenarios.body import body_capsules
from scenarios.geometry import obstacle_kind, true_ranges
from scenarios.measurement import barometers, imu, in_windows, uwb_ranges
from scenarios.spec import CellSpec
from scenarios.trajectories import worker_motion
from scenarios.world import (BODY, KIND_NAMES, LOS, PAPER_ROOM_MAX_M, PAPER_ROOM_MIN_M, Boxes, Placement, concat,
                             furniture_boxes, placement_for, robot_table_box)

_DERIV_STEP_S = 1e-3  # central differences of the analytic motions (exact to ~1e-6 for these smooth paths)
REPLAY_GRID_S = 0.02   # a replayed path is resampled at this step ...
REPLAY_SMOOTH_S = 0.1  # ... and smoothed over this window (motion-capture noise must not reach the IMU)


@dataclass(frozen=True, eq=False)
class RangeLabels:
    """Every scheduled UWB range of a run, with the simulator's ground truth about it.

    t_ns (T,) report times; anchor_ids (K,); true_range_m (T, K) geometric distance at the measurement
    instant; kind (T, K) obstacle code (world.LOS/BODY/ROBOT/FURNITURE/METAL, including scripted NLOS bursts);
    measured_m (T, K) raw reported range (NaN: not reported); nlos_bias_m, outlier, dropped (lost, also by an
    anchor outage or the tag's silence), scheduled (T, K).
    """

    t_ns: np.ndarray
    anchor_ids: tuple[str, ...]
    true_range_m: np.ndarray
    kind: np.ndarray
    measured_m: np.ndarray
    nlos_bias_m: np.ndarray
    outlier: np.ndarray
    dropped: np.ndarray
    scheduled: np.ndarray

    @property
    def los(self) -> np.ndarray:
        """(T, K) True where the direct path is clear."""
        return self.kind == LOS

    def nlos_fraction(self) -> dict[str, float]:
        """Fraction of each anchor's scheduled ranges whose direct path is blocked."""
        out = {}
        for k, a in enumerate(self.anchor_ids):
            s = self.scheduled[:, k]
            out[a] = float(np.mean(~self.los[s, k])) if s.any() else float("nan")
        return out

    def kind_fractions(self) -> dict[str, dict[str, float]]:
        """Per anchor: fraction of scheduled ranges blocked by each obstacle kind (and 'los')."""
        out = {}
        for k, a in enumerate(self.anchor_ids):
            s = self.scheduled[:, k]
            out[a] = {name: float(np.mean(self.kind[s, k] == code)) for code, name in KIND_NAMES.items()}
        return out


@dataclass(frozen=True, eq=False)
class SimulatedRun:
    """Everything one simulated run produced.

    records: time-ordered firmware_io records (RangeFrame, ImuSample, BaroSample tag/base, TruthSample).
    truth: (t_ns (N,), p_m (N, 3)) tag truth at the truth rate. ranges: per-range labels.
    range_offsets_m: the constant offsets inside the raw ranges; calibrated_offsets_m: what a calibration
    found (true + residual error), written to the cell file by `simulate`; range_sd_m: LOS noise sd.
    joints: (t_s (J,), q_rad (J, 7)) of the arm scenarios, None for the drill tasks and near-field scenarios.
    metadata: scenario name, kind, description, seed, duration and the resolved parameters; `tag_silent` (the
    windows without tag frames); near-field scenarios add `event` (nearfield.NearFieldEvent.as_dict()) and
    `robot` (program, start_s, cycle_s of the nominal cycle).
    """

    name: str
    seed: int
    cell: CellSpec
    records: tuple[SensorRecord, ...]
    truth: tuple[np.ndarray, np.ndarray]
    ranges: RangeLabels
    range_offsets_m: Mapping[str, float]
    calibrated_offsets_m: Mapping[str, float]
    calibration_sd_m: float
    range_sd_m: float
    joints: tuple[np.ndarray, np.ndarray] | None
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def comments(self) -> list[str]:
        """Header comment lines for a CSV log of this run."""
        m = self.metadata
        return [f"simulated by hrc-localizer scenarios: scenario={self.name} seed={self.seed} cell={self.cell.name}",
                f"{m.get('description', '')}",
                "nlos fraction per anchor: " + ", ".join(f"{a}={v:.2f}" for a, v in self.ranges.nlos_fraction().items())]


def _rng_streams(name: str, seed: int) -> dict[str, np.random.Generator]:
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    ss = np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])
    names = ("motion", "uwb", "baro", "imu", "timing", "calibration")
    return dict(zip(names, (np.random.default_rng(s) for s in ss.spawn(len(names)))))


def _stamp(rng: np.random.Generator, t_s: np.ndarray, jitter_sd_s: float) -> np.ndarray:
    """Reported integer-ns timestamps: the sampling instant plus host-side jitter, kept >= 0 and
    non-decreasing per stream (a receive clock never goes backwards)."""
    jitter = np.clip(rng.normal(0.0, jitter_sd_s, len(t_s)), -3 * jitter_sd_s, 3 * jitter_sd_s) if jitter_sd_s > 0 else 0.0
    t_ns = np.round((t_s + jitter) * 1e9).astype(np.int64)
    return np.maximum.accumulate(np.maximum(t_ns, 0))


class _Motion:
    """What the simulator needs from a moving tag: position, attitude and occluding capsules over time."""

    def __init__(self, tag, rotation, capsules):
        self.tag, self.rotation, self.capsules = tag, rotation, capsules


def _worker(scn, duration, rng, cell, room_lo, room_hi):
    cycle = np.array([c["p_m"] for c in scn["motion"]["cycle"]], float)
    origin = np.array(scn["worker"]["origin_xy_m"], float)
    ext_lo = np.minimum(cycle[:, :2].min(axis=0), origin) - 0.5
    ext_hi = np.maximum(cycle[:, :2].max(axis=0), origin) + 0.5
    placement = placement_for(cell, ext_lo, ext_hi)

    def transform(p):
        q = placement(p)
        q[..., 2] = np.clip(q[..., 2], room_lo[2] + 0.15, room_hi[2] - 0.2)  # low ceilings: stay inside
        return q

    motion = worker_motion(scn, duration, rng, transform, room_lo, room_hi)
    body = config.load_data("body")

    def capsules(t):
        caps = body_capsules(body, motion.posture, motion.origin(t), motion.yaw(t), motion.tag(t))
        return caps.a, caps.b, caps.radius, np.full(len(caps.radius), BODY)

    return _Motion(motion.tag, motion.tag_rotation, capsules), placement, None


def _nearfield(scn, duration, rng, cell, room_lo, room_hi):
    """(motion, placement, robot, event) of a near-field scenario: the worker's body and the nominal arm's
    links occlude; the lab furniture is placed around the worker's area as for the drill tasks."""
    from scenarios.nearfield import RobotFrame, nearfield_motion  # the arm needs robot_bridge: load it only here

    body, world = config.load_data("body"), config.load_data("world")
    motion, robot, event = nearfield_motion(scn, duration, rng, cell, room_lo, room_hi, body, world["robot_table"])
    frame = RobotFrame.of(cell)
    area = frame.point(np.array([[*scn["worker"]["stance_m"], 0.0]] + [c["p_m"] for c in scn["motion"]["cycle"]]))
    placement = placement_for(cell, area[:, :2].min(axis=0) - 0.5, area[:, :2].max(axis=0) + 0.5)
    n_body = len(body_capsules(body, motion.posture, motion.origin(np.zeros(1)), motion.yaw(np.zeros(1)),
                               motion.tag(np.zeros(1))).radius)

    def capsules(t):
        caps = body_capsules(body, motion.posture, motion.origin(t), motion.yaw(t), motion.tag(t))
        ra, rb, rr, rk = robot.capsules(t)
        return (np.concatenate([caps.a, ra], axis=1), np.concatenate([caps.b, rb], axis=1),
                np.concatenate([caps.radius, rr]), np.concatenate([np.full(n_body, BODY), rk]))

    return _Motion(motion.tag, motion.tag_rotation, capsules), placement, robot, event


def _world_boxes(scn, cell, placement, room_lo, room_hi) -> Boxes:
    world = config.load_data("world")
    boxes = furniture_boxes(world.get("box", []) + scn.get("box", []), placement, room_lo, room_hi)
    centre = tuple((room_lo[:2] + room_hi[:2]) / 2)
    identity = Placement(centre, centre, 1.0)  # the robot table is already in cell coordinates
    table = furniture_boxes([robot_table_box(cell, world["robot_table"])], identity, room_lo, room_hi)
    return concat(boxes, table)


def simulate(name: str, seed: int, cell: CellSpec, **overrides: Any) -> SimulatedRun:
    """Simulate scenario `name` (see `list_scenarios()`) with `seed` in `cell`.

    Keyword overrides change parameters by key path (see scenarios.config), e.g. `duration_s=30`,
    `uwb__mode="round_robin"`. Raises ValueError for an unknown scenario, seed or override.
    """
    scn, p = config.resolve(config.load_scenario(name), overrides)
    rng = _rng_streams(name, seed)
    room_lo, room_hi = cell.room_box()
    duration = float(scn["duration_s"])
    timing = p["timing"]
    if duration <= 0 or timing["tick_hz"] <= 0:
        raise ValueError("duration_s and timing.tick_hz must be positive")

    robot = event = None
    if scn["kind"] == "worker":
        motion, placement, joints = _worker(scn, duration, rng["motion"], cell, room_lo, room_hi)
    elif scn["kind"] == "nearfield":
        motion, placement, robot, event = _nearfield(scn, duration, rng["motion"], cell, room_lo, room_hi)
        joints = None
    else:
        from scenarios.arm import arm_motion  # the arm needs robot_bridge (Pinocchio): load it only here
        motion, placement, joints = arm_motion(scn, duration, cell, rng["motion"], room_lo, room_hi)
    return _sense(name, seed, scn, p, cell, rng, motion, placement, joints, robot, event)


def replay(t_s: np.ndarray, p_m: np.ndarray, seed: int, cell: CellSpec, name: str = "replay",
           boxes: Sequence[Mapping[str, Any]] = (), **overrides: Any) -> SimulatedRun:
    """Simulate the sensors along a given tag path: positions `p_m` (N, 3, m, cell frame) at times `t_s`
    (N,, s, increasing), e.g. the truth of a user's own recording, so that simulated data cover where the
    tag really goes. The path is smoothed over `REPLAY_SMOOTH_S` and interpolated by a cubic spline (the
    IMU sees its second derivative); the attitude is constant; no body occludes (a recording knows none),
    the world's furniture does, placed into the cell as for every scenario, and so do `boxes` (entries as in
    world.toml: name, material, min_m, max_m, in the cell frame). Overrides as for `simulate` (sensor
    parameters only: a replay has no scenario file)."""
    t = np.asarray(t_s, float) - float(t_s[0])
    pts = np.asarray(p_m, float).reshape(-1, 3)
    if len(t) < 4 or np.any(np.diff(t) <= 0):
        raise ValueError("a replayed path needs at least 4 samples at increasing times")
    scn, p = config.resolve({"kind": "replay", "duration_s": float(t[-1]),
                             "description": f"replay of a {t[-1]:.0f} s path"}, overrides)
    rng = _rng_streams(name, seed)
    grid = np.arange(0.0, t[-1] + 1e-9, REPLAY_GRID_S)
    path = np.stack([np.interp(grid, t, pts[:, k]) for k in range(3)], axis=1)
    width = max(1, int(round(REPLAY_SMOOTH_S / REPLAY_GRID_S)))
    kernel = np.ones(width) / width
    padded = np.pad(path, ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
    path = np.stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(3)], axis=1)
    from scipy.interpolate import CubicSpline  # (here: scipy.interpolate is 0.2 s of every run's start-up)
    spline = CubicSpline(grid, path, axis=0)
    tag = lambda tt: spline(np.clip(np.asarray(tt, float), 0.0, grid[-1]))  # noqa: E731
    rotation = lambda tt: Rotation.identity(len(np.atleast_1d(tt)))  # noqa: E731
    motion = _Motion(tag, rotation, lambda tt: (None, None, None, None))
    placement = placement_for(cell, PAPER_ROOM_MIN_M[:2], PAPER_ROOM_MAX_M[:2])
    return _sense(name, seed, scn, p, cell, rng, motion, placement, None, extra_boxes=boxes)


def _sense(name, seed, scn, p, cell, rng, motion, placement, joints, robot=None, event=None,
           extra_boxes=()) -> SimulatedRun:
    """Geometry, measurement models and records of a tag moving by `motion` in `cell` (`robot`, `event`: a
    near-field scenario's; `extra_boxes`: more obstacles, cell frame)."""
    room_lo, room_hi = cell.room_box()
    duration = float(scn["duration_s"])
    timing = p["timing"]
    boxes = _world_boxes(scn, cell, placement, room_lo, room_hi)
    if extra_boxes:
        centre = tuple((room_lo[:2] + room_hi[:2]) / 2)
        boxes = concat(boxes, furniture_boxes(list(extra_boxes), Placement(centre, centre, 1.0), room_lo, room_hi))

    # --- UWB ---------------------------------------------------------------------------------------
    anchors = cell.anchor_array()
    ids = cell.anchor_ids
    up = p["uwb"]
    uwb_rate = timing["tick_hz"] if up["mode"] == "synchronous" else up["round_robin_rate_hz"]
    t_u = np.arange(0.0, duration, 1.0 / uwb_rate) + timing["uwb_phase_s"]
    tag_u = motion.tag(t_u)
    kind = obstacle_kind(anchors, tag_u, boxes, *motion.capsules(t_u))
    d_true = true_ranges(anchors, tag_u)
    silent = list(p["radio"]["silent"]) + (list(event.silent) if event else [])
    meas = uwb_ranges(rng["uwb"], t_u, d_true, kind, up, anchor_ids=ids,
                      tag_silent=in_windows(t_u, silent, "radio.silent"))
    t_u_ns = _stamp(rng["timing"], t_u, timing["jitter_sd_s"])

    # --- barometers and IMU on the tick grid ----------------------------------------------------------
    t_b = np.arange(0.0, duration, 1.0 / timing["tick_hz"]) + timing["baro_phase_s"]
    baro = barometers(rng["baro"], t_b, motion.tag(t_b)[:, 2], cell.base_height_m, p["baro"], cell.tag_baro_offset_m)
    t_i = np.arange(0.0, duration, 1.0 / timing["tick_hz"]) + timing["imu_phase_s"]
    h = _DERIV_STEP_S
    acc_w = (motion.tag(t_i + h) - 2 * motion.tag(t_i) + motion.tag(t_i - h)) / h ** 2
    rot = motion.rotation(t_i)
    omega = (motion.rotation(t_i - h).inv() * motion.rotation(t_i + h)).as_rotvec() / (2 * h)
    im = imu(rng["imu"], t_i, acc_w, rot, omega, p["imu"])

    # --- truth -------------------------------------------------------------------------------------
    t_t = np.arange(0.0, duration, 1.0 / timing["truth_hz"])
    p_t = motion.tag(t_t)
    t_t_ns = np.round(t_t * 1e9).astype(np.int64)

    records = _assemble(rng["timing"], timing["jitter_sd_s"], ids, t_u_ns, meas.measured_m, t_b, baro, t_i, im,
                        t_t_ns, p_t, tag_sent_b=~in_windows(t_b, silent), tag_sent_i=~in_windows(t_i, silent))
    cal = rng["calibration"].normal(0.0, up["calibration_residual_sd_m"], len(ids))
    labels = RangeLabels(t_u_ns, ids, d_true, meas.kind, meas.measured_m, meas.nlos_bias_m, meas.outlier,
                         meas.dropped, meas.scheduled)
    meta = {"scenario": name, "kind": scn["kind"], "description": scn.get("description", ""), "seed": int(seed),
            "duration_s": duration, "placement_scale": placement.scale, "scenario_params": scn,
            "sensor_params": p, "furniture": list(boxes.names), "tag_silent": [dict(w) for w in silent],
            "acc_bias_mps2": im.acc_bias_mps2.tolist(), "gyro_bias_radps": im.gyro_bias_radps.tolist()}
    if event is not None:
        meta["event"] = event.as_dict()
        meta["robot"] = {"program": scn["robot"]["program"], "start_s": robot.start_s, "cycle_s": robot.cycle_s}
    return SimulatedRun(
        name=name, seed=int(seed), cell=cell, records=records, truth=(t_t_ns, p_t), ranges=labels,
        range_offsets_m=dict(zip(ids, meas.offset_m.tolist())),
        calibrated_offsets_m=dict(zip(ids, (meas.offset_m + cal).tolist())),
        calibration_sd_m=float(up["calibration_residual_sd_m"]), range_sd_m=float(up["los_sigma_m"]),
        joints=joints, metadata=meta)


_ORDER = {RangeFrame: 0, ImuSample: 1, BaroSample: 2, TruthSample: 3}


def _assemble(rng, jitter_sd_s, ids, t_u_ns, ranges, t_b, baro, t_i, im, t_t_ns, p_t, tag_sent_b, tag_sent_i
              ) -> tuple[SensorRecord, ...]:
    """All records in non-decreasing t_ns (ties: ranges, IMU, barometers, truth). tag_sent_b / tag_sent_i:
    which tag-barometer / IMU samples the tag's radio delivered (a lost frame keeps its seq number)."""
    out: list[SensorRecord] = []
    for seq, (t, row) in enumerate(zip(t_u_ns.tolist(), ranges.tolist())):
        r = {a: v for a, v in zip(ids, row) if v == v}  # NaN != NaN: not reported
        if r:  # a report in which every anchor was lost is never sent
            out.append(RangeFrame(t_ns=t, ranges_m=r, seq=seq))
    t_i_ns = _stamp(rng, t_i, jitter_sd_s)
    for seq, (t, a, g, q, sent) in enumerate(zip(t_i_ns.tolist(), im.acc_mps2.tolist(), im.gyro_radps.tolist(),
                                                 im.quat_wxyz.tolist(), tag_sent_i.tolist())):
        if sent:
            out.append(ImuSample(t_ns=t, acc_mps2=tuple(a), gyro_radps=tuple(g), quat_wxyz=tuple(q), seq=seq))
    t_tag_ns = _stamp(rng, t_b, jitter_sd_s)
    for seq, (t, pa, tc, sent) in enumerate(zip(t_tag_ns.tolist(), baro.tag_pa.tolist(), baro.tag_temp_c.tolist(),
                                                tag_sent_b.tolist())):
        if sent:
            out.append(BaroSample(t_ns=t, location="tag", pressure_pa=pa, temp_c=tc, seq=seq))
    if baro.base_pa is not None:
        t_base_ns = _stamp(rng, t_b, jitter_sd_s)
        for seq, (t, pa, tc) in enumerate(zip(t_base_ns.tolist(), baro.base_pa.tolist(), baro.base_temp_c.tolist())):
            out.append(BaroSample(t_ns=t, location="base", pressure_pa=pa, temp_c=tc, seq=seq))
    for t, pp in zip(t_t_ns.tolist(), p_t.tolist()):
        out.append(TruthSample(t_ns=t, p_m=tuple(pp)))
    out.sort(key=lambda r: (r.t_ns, _ORDER[type(r)]))
    return tuple(out)
