"""The tag barometer's offset against the truth, for `calibrate` (dual-barometer cells): motion capture,
or the tag held at surveyed points.

Two MS5611 can differ by up to 3 mbar (25 m) until they are zeroed side by side, and by a few cm after;
the cell's `barometer.tag_offset_m` says by how much the tag barometer reads high. A wrong `base_height_m`
looks the same and is corrected the same way. Where the truth is known, every referenced raw tag height (the
front end's, unfiltered: no EMA lag) is compared with the true z: the offset is the robust location of the
difference, its sd the spread of `BLOCK_S` block medians over sqrt(blocks) (the differences stay
correlated for seconds).

Only an offset beyond `SIGNIFICANT_M` is written: two sd of a pair zeroed side by side
(`HeightParams.dual_offset_sd_m`, which the estimators model). Smaller ones are the barometers' slow
errors of the calibration log, not a fixed offset: on the RCV logs the two halves of a recording measured
+0.031 / +0.004 m (seq1) and -0.031 / +0.012 m (seq2), and applying them made z worse on the other half
(seq1 0.038 -> 0.043 m, seq2 0.041 -> 0.050 m).

The difference must not follow the true height. Its regression slope on the truth is about 0 (the room's
temperature scales the barometric metres by a few %) and -2 with the tag and base barometers swapped
(the height is then 2 H_base - H_true): a slope beyond `MAX_SLOPE` is refused, once the truth moved
vertically by at least `MIN_TRUTH_SD_M`.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from hrc_localizer.calibrate import robust_location
from hrc_localizer.cell import MAX_TAG_OFFSET_M, Cell
from hrc_localizer.errors import InputError
from hrc_localizer.evaluate import interpolate_truth
from hrc_localizer.frontend import Frontend
from hrc_localizer.height import HeightParams
from hrc_localizer.pipeline import ticks
from hrc_localizer.sensor_log import SensorLog

BLOCK_S = 5.0          # block length for the offset's sd (s)
MIN_BLOCK_SAMPLES = 5  # a block with fewer heights does not count
MIN_SAMPLES = 50       # fewer heights with truth: no fit
MIN_TRUTH_SD_M = 0.1   # the slope is judged only when the true height moved this much (sd, m)
MAX_SLOPE = 0.5        # |slope| of (barometric - true z) on the true z: 0.03 for an 8 C warmer room, -2 swapped
SIGNIFICANT_M = 2.0 * HeightParams().dual_offset_sd_m  # smaller measured offsets are not written (module doc)


@dataclass(frozen=True)
class BaroCalibration:
    """`measured_m`: the height error left with the cell's `barometer.tag_offset_m` (m), with its sd;
    `tag_offset_m`: the cell's new offset (the old one plus what was measured when that is significant);
    `slope` of the height error on the true height (None: the truth hardly moved); heights used."""

    measured_m: float
    offset_sd_m: float
    tag_offset_m: float
    slope: float | None
    n_heights: int

    @property
    def applied(self) -> bool:
        return abs(self.measured_m) > SIGNIFICANT_M

    def line(self) -> str:
        slope = "-" if self.slope is None else f"{self.slope:+.3f}"
        what = (f"tag_offset_m = {self.tag_offset_m:+.3f} written to the cell" if self.applied else
                f"within a zeroed pair's +-{SIGNIFICANT_M:.2f} m: left to the estimator")
        return (f"barometer: the tag's height reads {self.measured_m:+.3f} m high (sd {self.offset_sd_m:.3f}, slope "
                f"on the true height {slope}, {self.n_heights} heights): {what}")


def with_tag_offset(cell: Cell, cal: BaroCalibration | None) -> Cell:
    if cal is None or not cal.applied:
        return cell
    return replace(cell, barometer=replace(cell.barometer, tag_offset_m=cal.tag_offset_m))


def still_truth(windows: Sequence[tuple[int, int, Sequence[float]]], step_ns: int = 50_000_000):
    """(t_ns, p_m) truth samples from holds at surveyed points, (t_start_ns, t_end_ns, p_m) each: the point
    every `step_ns` through its window (nothing between windows)."""
    t, p = [], []
    for t0, t1, point in windows:
        ts = np.arange(int(t0), int(t1) + 1, step_ns, dtype=np.int64)
        t.append(ts)
        p.append(np.tile(np.asarray(point, float), (len(ts), 1)))
    return (np.concatenate(t), np.concatenate(p)) if t else (np.zeros(0, np.int64), np.zeros((0, 3)))


def calibrate_barometer(log: SensorLog, cell: Cell, file: str = "", truth=None) -> BaroCalibration | None:
    """The fit for `cell` from `log` (module doc) against `truth` (t_ns, p_m), by default the log's own
    (motion capture; `still_truth` for holds at surveyed points); None without two barometers or enough
    truth. `InputError` when the barometric height moves against or apart from the truth, or the offset is
    more than two MS5611 can have."""
    if cell.barometer.base_height_m is None or not (log.has_tag_baro and log.has_base_baro):
        return None
    heights = [h for inputs in ticks(log.sensor_records(), Frontend(cell)) for h in inputs.new_heights]
    truth_t, truth_p = log.truth() if truth is None else truth
    if len(heights) < MIN_SAMPLES or len(truth_t) < 2:
        return None
    t_ns = np.array([h.t_ns for h in heights], dtype=np.int64)
    true_p, known = interpolate_truth(t_ns, np.asarray(truth_t, dtype=np.int64), truth_p)
    if known.sum() < MIN_SAMPLES:
        return None
    t_ns, true_z = t_ns[known], true_p[known, 2]
    error = np.array([h.z_m for h in heights])[known] - true_z
    offset, scale, inliers = robust_location(error)
    slope = None
    if float(np.std(true_z[inliers])) >= MIN_TRUTH_SD_M:
        slope = float(np.polyfit(true_z[inliers] - true_z[inliers].mean(), error[inliers], 1)[0])
        if abs(slope) > MAX_SLOPE:
            why = ("moves against the true height: tag and base barometers swapped (their `location`, or their "
                   "ports)?" if slope < -1.0 else "does not follow the true height: a barometer not on the tag?")
            raise InputError(f"the barometric height {why} (slope {slope:+.2f} of its error on the true height; "
                             "0 when right, -2 when swapped)", file=file)
    blocks = (t_ns - t_ns[0]) // int(BLOCK_S * 1e9)
    medians = [float(np.median(error[inliers & (blocks == b)])) for b in np.unique(blocks)
               if (inliers & (blocks == b)).sum() >= MIN_BLOCK_SAMPLES]
    sd = (float(np.std(medians, ddof=1)) / np.sqrt(len(medians)) if len(medians) >= 2
          else scale / np.sqrt(inliers.sum()))
    total = cell.barometer.tag_offset_m + offset
    if abs(total) > MAX_TAG_OFFSET_M:
        raise InputError(f"the barometric height is {offset:+.1f} m off the truth, more than two MS5611 can differ "
                         f"({MAX_TAG_OFFSET_M:g} m): base_height_m, or the barometers' data, do not belong to this "
                         "cell", file=file)
    return BaroCalibration(offset, sd, total if abs(offset) > SIGNIFICANT_M else cell.barometer.tag_offset_m,
                           slope, int(inliers.sum()))
