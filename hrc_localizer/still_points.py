"""Calibration without motion capture: the tag held still at surveyed points (`calibrate --points`).

The points file (CSV, UTF-8, a BOM is accepted, `#` starts a comment line) has one row per hold:

    t_start_s,t_end_s,x_m,y_m,z_m
    12.0,22.0,0.50,-1.00,1.50

times on the sensor log's clock (s), the surveyed tag position in the cell's frame (m). Every window is
first checked for motion from the sensors themselves, never from truth:

* ranges: each anchor's ranges in the window, cut into consecutive chunks (about `MOTION_BLOCK_S` each, at
  least `MIN_RANGES_PER_CHUNK` ranges); its drift is the largest distance of a chunk median from the
  window's median. Moving the tag changes the ranges to most anchors, a multipath change usually to one,
  so the test is the median drift over the anchors: above `MOTION_RANGE_M` the tag moved (or most anchors
  lost their line of sight). Measured: real still windows 0.005-0.037 m (single UTIL anchors up to 0.23 m
  while the motion capture moved < 2 cm), simulated holds 0.045 m median, 0.064 m at p90; windows that
  include a 3 s carry 0.12 m at least, 0.75 m median;
* IMU, when the log has one: the gravity-removed acceleration (through the attitude quaternion when
  present, `height.VerticalSpeed.dynamic_accel`) in 1 s blocks; an RMS above `STILL_ACC_RMS_MPS2` means
  the tag was carried (a 0.5 m move in 1 s peaks at 2.9 m/s^2; resting tags read 0.02 m/s^2 on the UTIL
  drone, 0.4-0.85 m/s^2 of noise on the simulated IMU). Turning the tag in place is not motion here.

Then, per anchor, residual = range - |point - anchor| in every window: the window offset is the robust
location of its residuals, the anchor's offset the median of its window offsets (the mean of two). Each
point adds its own bias (multipath, antenna pattern, the body): `POINT_BIAS_SD_M` per point, measured as
0.054 m on simulated holds and 0.02-0.12 m between real holds and the flight's offsets. So the offset sd is
the largest of: the spread of the window offsets / sqrt(windows) (x 1.25 for a median), the noise sd /
sqrt(ranges), and `POINT_BIAS_SD_M` / sqrt(windows). The noise sd is the robust spread of all residuals
about the offset, never below the cell's prior `range_sd_m`: a resting tag sees less noise than a moving
one (RCV log: 0.006-0.03 m at rest, 0.11-0.13 m in flight). The refusals of `hrc_localizer.calibrate`
apply, plus a window whose ranges do not fit its point (median over anchors of |window offset - anchor
offset| above `WINDOW_MISMATCH_M`: wrong coordinates, or the times of another hold).

`still_windows_from_truth` cuts such windows from a log with motion capture, to check the method against
the truth-based calibration (scripts/check_still_calibration.py).
"""
from __future__ import annotations

import csv
import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from firmware_io.records import ImuSample
from hrc_localizer.calibrate import (AnchorCalibration, AnchorRanges, check_anchor, plausible_anchor_ranges,
                                     robust_location)
from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError, read_text_file
from hrc_localizer.height import HeightParams, VerticalSpeed
from hrc_localizer.sensor_log import SensorLog

COLUMNS = ("t_start_s", "t_end_s", "x_m", "y_m", "z_m")
MIN_WINDOW_S = 2.0            # a shorter hold has fewer than two 1 s blocks: motion cannot be seen
MOTION_BLOCK_S = 1.0          # chunk length for the motion checks
MIN_RANGES_PER_CHUNK = 3      # a chunk median of fewer ranges is noise
MOTION_RANGE_M = 0.15         # median drift over the anchors above this: the tag moved (see above)
STILL_ACC_RMS_MPS2 = 1.0      # gravity-removed acceleration RMS in a 1 s block: the tag was carried
MIN_RANGES_PER_WINDOW = 3     # an anchor with fewer ranges in a window does not use that window
MIN_WINDOWS_PER_ANCHOR = 2    # one window cannot separate the offset from that point's bias
WINDOW_MISMATCH_M = 0.30      # median |window offset - anchor offset| over anchors: the point is wrong
POINT_BIAS_SD_M = 0.06        # sd of one point's own bias (see above)
MEDIAN_EFFICIENCY = 1.2533    # sd of a median / sd of a mean, for Gaussian samples


@dataclass(frozen=True)
class StillPoint:
    """One hold: its line in the points file, the window [t_start_ns, t_end_ns] and the position p_m (m)."""

    line: int
    t_start_ns: int
    t_end_ns: int
    p_m: tuple[float, float, float]

    @property
    def duration_s(self) -> float:
        return (self.t_end_ns - self.t_start_ns) * 1e-9

    def name(self) -> str:
        return f"window {self.t_start_ns * 1e-9:.2f}-{self.t_end_ns * 1e-9:.2f} s"


@dataclass(frozen=True)
class WindowReport:
    """What the checks saw in one window: ranges used, anchors with ranges, the median drift over the
    anchors (m, None when no anchor had enough ranges), the largest single-anchor drift and its anchor, the
    largest IMU block RMS (m/s^2, None without IMU), the window's own offset per anchor (m) and its median
    mismatch to the anchors' offsets (m)."""

    point: StillPoint
    n_ranges: int
    anchors: tuple[str, ...]
    range_drift_m: float | None
    worst_drift_m: float | None
    worst_anchor: str | None
    imu_rms_mps2: float | None
    offsets_m: dict[str, float] = dataclasses.field(default_factory=dict)
    mismatch_m: float = float("nan")


# --- the points file -----------------------------------------------------------------------------------

def read_points(path: str | Path) -> tuple[StillPoint, ...]:
    """Parse and validate a points file; every problem is an `InputError` naming the file and the line."""
    path = Path(path)
    text = read_text_file(path, "points file")
    rows = [(i, line) for i, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise InputError(f"empty points file (expected the header {','.join(COLUMNS)})", file=path)
    header_line, header_text = rows[0]
    header = [h.strip() for h in next(csv.reader([header_text]))]
    if sorted(header) != sorted(COLUMNS):
        raise InputError(f"the header must name the columns {','.join(COLUMNS)}, got {','.join(header)}",
                         file=path, line=header_line)
    index = {c: header.index(c) for c in COLUMNS}
    points: list[StillPoint] = []
    for line_no, line in rows[1:]:
        fields = next(csv.reader([line]))
        if len(fields) != len(COLUMNS):
            raise InputError(f"row has {len(fields)} fields, the header has {len(COLUMNS)}", file=path, line=line_no)
        v = {c: _number(fields[index[c]], path, line_no, c) for c in COLUMNS}
        t0, t1 = v["t_start_s"], v["t_end_s"]
        if t1 <= t0:
            raise InputError(f"t_end_s {t1} is not after t_start_s {t0}", file=path, line=line_no)
        if t1 - t0 < MIN_WINDOW_S:
            raise InputError(f"the window is {t1 - t0:.2f} s; a hold needs at least {MIN_WINDOW_S} s to show "
                             f"that the tag stood still", file=path, line=line_no)
        point = StillPoint(line_no, round(t0 * 1e9), round(t1 * 1e9), (v["x_m"], v["y_m"], v["z_m"]))
        for other in points:
            if point.t_start_ns < other.t_end_ns and other.t_start_ns < point.t_end_ns:
                raise InputError(f"the window overlaps the one on line {other.line}: the tag cannot be at two "
                                 f"points at once", file=path, line=line_no)
        points.append(point)
    if not points:
        raise InputError("no still points (only the header)", file=path)
    return tuple(points)


def _number(text: str, path: Path, line: int, column: str) -> float:
    try:
        v = float(text.strip())
    except ValueError:
        raise InputError(f"{text.strip()!r} is not a number", file=path, line=line, column=column) from None
    if not math.isfinite(v):
        raise InputError(f"{text.strip()!r} is not a finite number", file=path, line=line, column=column)
    return v


def write_points(path: str | Path, points: Sequence[tuple[float, float, Sequence[float]]],
                 comments: Sequence[str] = ()) -> None:
    """Write (t_start_s, t_end_s, (x, y, z)) windows as a points file (times to 1 ms, positions to 1 mm)."""
    lines = [f"# {c}" for c in comments] + [",".join(COLUMNS)]
    lines += [f"{t0:.3f},{t1:.3f},{p[0]:.3f},{p[1]:.3f},{p[2]:.3f}" for t0, t1, p in points]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


# --- motion checks -------------------------------------------------------------------------------------

def anchor_drift_m(t_ns: np.ndarray, range_m: np.ndarray, duration_s: float) -> float | None:
    """Largest distance (m) of a chunk median from the median of one anchor's ranges in a window, or None
    when there are too few ranges for two chunks."""
    n_chunks = min(int(duration_s // MOTION_BLOCK_S), len(range_m) // MIN_RANGES_PER_CHUNK)
    if n_chunks < 2:
        return None
    ordered = range_m[np.argsort(t_ns, kind="stable")]
    centre = float(np.median(ordered))
    return max(abs(float(np.median(c)) - centre) for c in np.array_split(ordered, n_chunks))


def imu_block_rms_mps2(samples: Sequence[ImuSample], t_start_ns: int) -> float | None:
    """Largest per-block (`MOTION_BLOCK_S`) RMS of the gravity-removed acceleration (m/s^2), None without
    samples."""
    if not samples:
        return None
    dynamic = VerticalSpeed(HeightParams())  # fresh gravity estimate per window
    block_ns = int(MOTION_BLOCK_S * 1e9)
    sums: dict[int, list[float]] = {}
    last_ns = None
    for s in samples:
        dt_s = 0.0 if last_ns is None else (s.t_ns - last_ns) * 1e-9
        last_ns = s.t_ns
        horizontal, vertical = dynamic.dynamic_accel(s, dt_s)
        acc = sums.setdefault((s.t_ns - t_start_ns) // block_ns, [0.0, 0])
        acc[0] += horizontal * horizontal + vertical * vertical
        acc[1] += 1
    return max(math.sqrt(total / n) for total, n in sums.values())


def check_window(point: StillPoint, ranges: dict[str, AnchorRanges], imu: Sequence[ImuSample],
                 points_file: str) -> WindowReport:
    """The window's report; `InputError` naming the window when it holds no ranges, when motion cannot be
    checked, or when the ranges or the IMU say the tag moved."""
    where = dict(file=points_file, line=point.line)
    inside = {a: _in_window(ar, point) for a, ar in ranges.items()}
    n = sum(len(r) for _, r in inside.values())
    if n == 0:
        raise InputError(f"{point.name()}: no UWB ranges of the cell's anchors in the log", **where)
    drifts = {a: anchor_drift_m(t, r, point.duration_s) for a, (t, r) in inside.items()}
    drifts = {a: d for a, d in drifts.items() if d is not None}
    rms = imu_block_rms_mps2(imu, point.t_start_ns)
    if not drifts and rms is None:
        raise InputError(f"{point.name()}: only {n} ranges and no IMU: too few to check that the tag stood "
                         f"still (need {2 * MIN_RANGES_PER_CHUNK} ranges of one anchor)", **where)
    drift = float(np.median(list(drifts.values()))) if drifts else None
    worst = max(drifts, key=drifts.get) if drifts else None
    if drift is not None and drift > MOTION_RANGE_M:
        raise InputError(f"{point.name()}: the ranges drift by {drift:.2f} m (median over {len(drifts)} anchors, "
                         f"more than {MOTION_RANGE_M} m): the tag moved, or most anchors lost their line of "
                         f"sight; shorten the window to the still part or hold the tag in view of the anchors",
                         **where)
    if rms is not None and rms > STILL_ACC_RMS_MPS2:
        raise InputError(f"{point.name()}: the tag moved (IMU acceleration {rms:.2f} m/s^2 RMS in a 1 s block, "
                         f"more than {STILL_ACC_RMS_MPS2}): shorten the window to the still part", **where)
    return WindowReport(point, n, tuple(a for a, (_, r) in inside.items() if len(r)), drift,
                        drifts[worst] if worst else None, worst, rms)


def _in_window(ar: AnchorRanges, point: StillPoint) -> tuple[np.ndarray, np.ndarray]:
    m = (ar.t_ns >= point.t_start_ns) & (ar.t_ns <= point.t_end_ns)
    return ar.t_ns[m], ar.range_m[m]


# --- calibration ---------------------------------------------------------------------------------------

def calibrate_still_points(log: SensorLog, cell: Cell, points: Sequence[StillPoint], points_file: str
                           ) -> tuple[list[AnchorCalibration], list[WindowReport]]:
    """Calibrate every anchor of `cell` from the holds in `points` (the log's truth, if any, is not used)."""
    ranges = plausible_anchor_ranges(log, cell)
    imu = [r for r in log.records if isinstance(r, ImuSample)]
    imu_t = np.array([s.t_ns for s in imu], dtype=np.int64)
    reports = []
    for point in points:
        lo = np.searchsorted(imu_t, point.t_start_ns, side="left")
        hi = np.searchsorted(imu_t, point.t_end_ns, side="right")
        reports.append(check_window(point, ranges, imu[lo:hi], points_file))

    window_offsets: dict[str, dict[int, float]] = {}
    cals = []
    for anchor in cell.anchors:
        residuals, per_window = [], {}
        for k, point in enumerate(points):
            _, r = _in_window(ranges[anchor.id], point)
            if len(r) < MIN_RANGES_PER_WINDOW:
                continue
            res = r - float(np.linalg.norm(np.array(point.p_m) - np.array(anchor.position_m)))
            per_window[k] = robust_location(res)[0]
            residuals.append(res)
        if len(per_window) < MIN_WINDOWS_PER_ANCHOR:
            raise InputError(f"anchor {anchor.id}: ranges in {len(per_window)} still window(s) (at least "
                             f"{MIN_RANGES_PER_WINDOW} ranges each); one point cannot separate the offset from "
                             f"that point's bias: need {MIN_WINDOWS_PER_ANCHOR}", file=points_file)
        locs = np.array(list(per_window.values()))
        offset = float(np.median(locs))
        pooled = np.concatenate(residuals)
        _, sd, inliers = robust_location(pooled - offset)
        check_anchor(anchor.id, offset, sd, points_file)
        k = len(locs)
        spread = float(np.std(locs, ddof=1)) / math.sqrt(k) * (MEDIAN_EFFICIENCY if k > 2 else 1.0)
        offset_sd = max(spread, sd / math.sqrt(int(inliers.sum())), POINT_BIAS_SD_M / math.sqrt(k))
        window_offsets[anchor.id] = per_window
        cals.append(AnchorCalibration(anchor.id, offset, offset_sd, max(sd, anchor.range_sd_m), len(pooled),
                                      float(1 - inliers.mean()), ranges[anchor.id].n_impossible))

    offsets = {c.anchor_id: c.offset_m for c in cals}
    for k, report in enumerate(reports):
        gaps = [abs(w[k] - offsets[a]) for a, w in window_offsets.items() if k in w]
        mismatch = float(np.median(gaps)) if gaps else float("nan")
        if mismatch > WINDOW_MISMATCH_M:
            raise InputError(f"{report.point.name()}: the ranges do not fit the surveyed point (they differ from the "
                             f"other windows' offsets by a median {mismatch:.2f} m over {len(gaps)} anchors, more than "
                             f"{WINDOW_MISMATCH_M} m): wrong coordinates, or the times of another hold?",
                             file=points_file, line=report.point.line)
        reports[k] = dataclasses.replace(report, mismatch_m=mismatch,
                                         offsets_m={a: w[k] for a, w in window_offsets.items() if k in w})
    return cals, reports


# --- still windows from motion capture (to check the method) -------------------------------------------

def still_windows_from_truth(truth_t_ns: np.ndarray, truth_p_m: np.ndarray, max_motion_m: float = 0.02,
                             min_duration_s: float = 3.0, margin_s: float = 0.0
                             ) -> list[tuple[float, float, tuple[float, float, float]]]:
    """Stretches in which the truth stays inside a box of diagonal `max_motion_m` (m) for at least
    `min_duration_s`, shortened by `margin_s` at both ends (kept when still `MIN_WINDOW_S` long), as
    (t_start_s, t_end_s, mean position) in time order. The longest stretches are taken first, never
    overlapping."""
    t_s = np.asarray(truth_t_ns, dtype=float) * 1e-9
    p = np.asarray(truth_p_m, dtype=float)
    first = _earliest_starts(p, max_motion_m)
    n = len(t_s)
    # (first[j], j) is maximal when one more sample would force a later start
    spans = [(first[j], j) for j in range(n) if (j == n - 1 or first[j + 1] > first[j])
             and t_s[j] - t_s[first[j]] >= min_duration_s]
    taken: list[tuple[int, int]] = []
    for i, j in sorted(spans, key=lambda s: t_s[s[1]] - t_s[s[0]], reverse=True):
        if all(j < a or i > b for a, b in taken):
            taken.append((i, j))
    out = []
    for i, j in sorted(taken):
        t0, t1 = t_s[i] + margin_s, t_s[j] - margin_s
        if t1 - t0 >= MIN_WINDOW_S:
            keep = (t_s >= t0) & (t_s <= t1)
            out.append((float(t0), float(t1), tuple(float(x) for x in p[keep].mean(axis=0))))
    return out


def _earliest_starts(p: np.ndarray, max_diag_m: float) -> list[int]:
    """For every sample j, the earliest i such that p[i..j] fits in a box of diagonal `max_diag_m`
    (sliding window with monotonic queues of the per-axis minimum and maximum: O(N))."""
    lows = [deque() for _ in range(3)]
    highs = [deque() for _ in range(3)]
    first, i = [], 0
    for j in range(len(p)):
        for k in range(3):
            while lows[k] and p[lows[k][-1], k] >= p[j, k]:
                lows[k].pop()
            lows[k].append(j)
            while highs[k] and p[highs[k][-1], k] <= p[j, k]:
                highs[k].pop()
            highs[k].append(j)
        while math.dist([p[highs[k][0], k] for k in range(3)], [p[lows[k][0], k] for k in range(3)]) > max_diag_m:
            i += 1
            for q in (*lows, *highs):
                while q[0] < i:
                    q.popleft()
        first.append(i)
    return first
