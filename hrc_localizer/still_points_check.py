"""Checks of the still-point calibration against motion capture (scripts/check_still_calibration.py, tests).

* `real_log_check(log, cell)`: still windows cut from the log's truth (< 2 cm for >= 3 s), shortened at both
  ends in `SHORTEN_STEP_S` steps until the motion checks accept them (what the error message tells a user
  to do, at most `MAX_SHORTEN_S`); offsets from the holds against offsets from the whole flight, and the
  robust-ekf `locate` error over the whole log with each calibration.
* `simulated_session(n_points, hold_s, seed, on_stand)`: the simulator's worker (task 2, paper cell)
  holding the tag still at `n_points` seeded points spread over a working volume for `hold_s` each, with
  the true offsets. `on_stand=True` puts the tag on a stand with the person away from it: the body, which
  the simulator keeps at the worker's place, is made transparent to UWB (its NLOS bias and extra dropouts
  removed). `offset_errors` calibrates a session from its hold schedule (never from truth).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hrc_localizer.calibrate import AnchorCalibration, calibrate, calibrated_cell
from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.methods import make_estimator
from hrc_localizer.evaluate import Track, metrics
from hrc_localizer.pipeline import localize
from hrc_localizer.sensor_log import SensorLog
from hrc_localizer.still_points import StillPoint, WindowReport, calibrate_still_points, still_windows_from_truth

SHORTEN_STEP_S = 0.5
MAX_SHORTEN_S = 2.0
SIM_SCENARIO = "task2"                              # a standing worker: the body occludes some anchors
SIM_VOLUME_M = ((-1.5, -1.5, 0.6), (1.5, 1.5, 1.8))  # working volume the points are drawn in (paper cell)
SIM_MOVE_S = 3.0                                    # carrying the tag from one point to the next
SIM_SETTLE_S = 0.5                                  # left out at both ends of a hold, as a user would


@dataclass(frozen=True)
class RealLogCheck:
    """Offsets from motion capture and from the holds, the holds used (with their reports), the margin they
    needed (s), the refusals on the way, and the locate metrics with each calibration and with the
    uncalibrated cell."""

    mocap: list[AnchorCalibration]
    still: list[AnchorCalibration]
    windows: list[WindowReport]
    margin_s: float
    refusals: list[str]
    locate_mocap: dict
    locate_still: dict
    locate_uncalibrated: dict


def _points(windows) -> list[StillPoint]:
    return [StillPoint(k + 2, round(t0 * 1e9), round(t1 * 1e9), p) for k, (t0, t1, p) in enumerate(windows)]


def real_log_check(log: SensorLog, cell: Cell, method: str = "robust-ekf") -> RealLogCheck:
    """Still-point calibration of a real log with truth, compared with the motion-capture calibration."""
    mocap = calibrate(log, cell)
    refusals: list[str] = []
    margin = 0.0
    while True:
        windows = still_windows_from_truth(*log.truth(), margin_s=margin)
        try:
            still, reports = calibrate_still_points(log, cell, _points(windows), "truth windows")
            break
        except InputError as exc:
            refusals.append(f"margin {margin:.1f} s: {exc}")
            margin += SHORTEN_STEP_S
            if margin > MAX_SHORTEN_S:
                raise
    truth = log.truth()
    scores = []
    for c in (calibrated_cell(cell, mocap), calibrated_cell(cell, still), cell):
        scores.append(metrics(Track.from_estimates(localize(log.sensor_records(), c, make_estimator(method, c))), *truth))
    return RealLogCheck(mocap, still, reports, margin, refusals, *scores)


@dataclass(frozen=True, eq=False)
class SimulatedSession:
    """A simulated still-point session: the log (without truth), the cell, the holds (from the schedule),
    the true offsets and the truth (t_ns (N,), p_m (N, 3)), kept apart."""

    log: SensorLog
    cell: Cell
    points: list[StillPoint]
    true_offsets_m: dict[str, float]
    truth: tuple[np.ndarray, np.ndarray]


def simulated_session(n_points: int, hold_s: float, seed: int, on_stand: bool = False,
                      tag_baro_offset_m: float = 0.0) -> SimulatedSession:
    """The worker holds the tag still at `n_points` points drawn uniformly in `SIM_VOLUME_M` (seeded) for
    `hold_s` each (plus `SIM_SETTLE_S` at both ends), carrying it `SIM_MOVE_S` between them; `on_stand`:
    the tag stands alone at each point (no body in the line of sight); the tag barometer reads
    `tag_baro_offset_m` high (a pair never zeroed; the session's cell does not know it)."""
    import scenarios
    from firmware_io.records import TruthSample
    from hrc_localizer.cell import load_cell
    from hrc_localizer.scenario_bridge import to_cell_spec

    rng = np.random.default_rng([seed, n_points, round(hold_s * 1000)])
    lo, hi = (np.array(v) for v in SIM_VOLUME_M)
    targets = rng.uniform(lo, hi, (n_points, 3))
    dwell = hold_s + 2 * SIM_SETTLE_S
    cycle = [{"p_m": p.tolist(), "move_s": SIM_MOVE_S, "dwell_s": dwell} for p in targets]
    duration = n_points * dwell + (n_points - 1) * SIM_MOVE_S
    cell = load_cell(scenarios.default_cell_path())
    no_body = {}
    if on_stand:  # the body's NLOS bias vanishes and its dropouts become the LOS ones
        los_dropout = scenarios.config.load_data("sensors")["uwb"]["dropout_los"]
        no_body = dict(uwb__nlos__body__median_m=1e-9, uwb__nlos__body__sigma=0.0, uwb__nlos__body__dropout=los_dropout)
    spec = replace(to_cell_spec(cell), tag_baro_offset_m=tag_baro_offset_m)
    run = scenarios.simulate(SIM_SCENARIO, seed=seed, cell=spec, duration_s=duration, motion__cycle=cycle,
                   motion__dwell_scale=[1.0, 1.0], motion__move_scale=[1.0, 1.0], motion__via_sd_m=[0.0, 0.0, 0.0],
                   motion__hand_sway_m=[0.002, 0.002, 0.002], worker__sway_m=0.002, **no_body)
    records = tuple(r for r in run.records if not isinstance(r, TruthSample))  # no motion capture here
    log = SensorLog(path=f"<simulated {n_points} points x {hold_s} s, seed {seed}{', on a stand' if on_stand else ''}>", records=records,
                    anchor_ids=cell.anchor_ids, ignored_columns=(), has_tag_baro=True, has_base_baro=True,
                    has_imu=True)
    points = []
    for k, p in enumerate(targets):
        start = k * (dwell + SIM_MOVE_S) + SIM_SETTLE_S
        points.append(StillPoint(k + 2, round(start * 1e9), round((start + hold_s) * 1e9), tuple(map(float, p))))
    return SimulatedSession(log, cell, points, dict(run.range_offsets_m), run.truth)


def offset_errors(session: SimulatedSession) -> tuple[np.ndarray, np.ndarray, int]:
    """(still-point offset - true offset, claimed offset sd) per anchor (m), and the number of holds
    dropped because the checks refused them (as a user would drop a point and choose another)."""
    points = list(session.points)
    while True:
        try:
            cals, _ = calibrate_still_points(session.log, session.cell, points, session.log.path)
            break
        except InputError as exc:
            refused = [p for p in points if p.line == exc.line]
            if not refused:  # not a window's fault (an anchor with too few holds left): nothing to drop
                raise
            points.remove(refused[0])
    err = np.array([c.offset_m - session.true_offsets_m[c.anchor_id] for c in cals])
    return err, np.array([c.offset_sd_m for c in cals]), len(session.points) - len(points)
