"""Per-anchor range offset and noise calibration from a log with ground truth.

For every range, residual = raw range - distance(truth at that time, anchor). NLOS errors are positive and
heavy-tailed, so the offset is a robust location (median after trimming beyond 3 scaled MADs, iterated)
and the LOS noise sd is the scaled MAD of the trimmed residuals. The offset's standard deviation comes from
the spread of per-block offsets (blocks of `block_s` seconds), which respects the residuals' correlation in
time instead of pretending every sample is independent.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_io.records import RangeFrame
from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.evaluate import interpolate_truth
from hrc_localizer.sensor_log import SensorLog

MAD_TO_SD = 1.4826


@dataclass(frozen=True)
class AnchorCalibration:
    anchor_id: str
    offset_m: float
    offset_sd_m: float
    range_sd_m: float
    n_ranges: int
    outlier_fraction: float


def robust_location(x: np.ndarray, n_iter: int = 5, k: float = 3.0) -> tuple[float, float, np.ndarray]:
    """(location, scale, inlier mask) by iterated median / MAD trimming."""
    mask = np.ones(len(x), bool)
    loc, scale = float(np.median(x)), 0.0
    for _ in range(n_iter):
        loc = float(np.median(x[mask]))
        scale = max(MAD_TO_SD * float(np.median(np.abs(x[mask] - loc))), 1e-3)
        new = np.abs(x - loc) <= k * scale
        if new.sum() < 10 or np.array_equal(new, mask):
            break
        mask = new
    return loc, scale, mask


def calibrate(log: SensorLog, cell: Cell, block_s: float = 5.0, min_ranges: int = 30) -> list[AnchorCalibration]:
    truth_t, truth_p = log.truth()
    if len(truth_t) < 2:
        raise InputError("calibration needs ground truth (true_x_m, true_y_m, true_z_m columns)", file=log.path)
    out = []
    for anchor in cell.anchors:
        t, r = [], []
        for rec in log.records:
            if isinstance(rec, RangeFrame) and anchor.id in rec.ranges_m:
                t.append(rec.t_ns)
                r.append(rec.ranges_m[anchor.id])
        t_ns, raw = np.array(t, dtype=np.int64), np.array(r, dtype=float)
        p, known = interpolate_truth(t_ns, truth_t, truth_p)
        t_ns, raw, p = t_ns[known], raw[known], p[known]
        if len(raw) < min_ranges:
            raise InputError(f"anchor {anchor.id}: only {len(raw)} ranges with truth (need {min_ranges})", file=log.path)
        res = raw - np.linalg.norm(p - np.array(anchor.position_m), axis=1)
        offset, sd, inliers = robust_location(res)
        blocks = ((t_ns - t_ns[0]) // int(block_s * 1e9)).astype(int)
        block_offsets = [float(np.median(res[(blocks == b) & inliers]))
                         for b in np.unique(blocks) if ((blocks == b) & inliers).sum() >= 5]
        offset_sd = (float(np.std(block_offsets, ddof=1)) / np.sqrt(len(block_offsets))
                     if len(block_offsets) >= 2 else sd)
        out.append(AnchorCalibration(anchor.id, offset, offset_sd, sd, len(raw), float(1 - inliers.mean())))
    return out
