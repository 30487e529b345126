"""Per-anchor range offset and noise calibration from a log in which the tag's true position is known.

Two sources of that position share everything below: motion-capture truth in the log (`calibrate`) and
surveyed points at which the tag was held still (`hrc_localizer.still_points`). For every range,
residual = raw range - distance(true position, anchor). NLOS errors are positive and heavy-tailed, so the
offset is a robust location (median after trimming beyond 3 scaled MADs, iterated) and the LOS noise sd is
the scaled MAD of the trimmed residuals. With motion capture, the offset's standard deviation comes from the
spread of per-block offsets (blocks of `block_s` seconds), which respects the residuals' correlation in
time instead of pretending every sample is independent.

Impossible data is refused, never calibrated (a one-line `InputError` naming the anchor):

* ranges the front end would reject (`frontend.plausible_range`: 0 < r < anchor-cloud diameter + margin)
  are dropped, and an anchor with more than `MAX_IMPOSSIBLE_FRACTION` of them is broken or mislabelled;
* an offset beyond +-`MAX_ABS_OFFSET_M`: real UWB offsets are antenna and processing delays of 0.15-0.4 m
  (measured here: -0.19 to -0.37 m on the UTIL log, +0.25 to +0.28 m on the RCV log); a larger one means
  the anchor's position, its id or the whole cell does not belong to the log;
* a residual spread (robust sd) beyond `MAX_RESIDUAL_SD_M`: the worst real anchor measured 0.31 m, while
  truth from another layout gave 1.0-1.6 m and two swapped anchors 1.4-1.5 m.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_io.records import RangeFrame
from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.evaluate import interpolate_truth
from hrc_localizer.frontend import max_plausible_range_m, plausible_range
from hrc_localizer.sensor_log import SensorLog

MAD_TO_SD = 1.4826
MAX_ABS_OFFSET_M = 1.0          # |offset| above this is not an antenna delay (see the module docstring)
MAX_RESIDUAL_SD_M = 0.5         # robust residual sd above this: truth and anchor position disagree
MAX_IMPOSSIBLE_FRACTION = 0.10  # real ranging gives 0.1-1 % absurd ranges; 10 % means a broken channel
MIN_SCALE_M = 1e-3              # floor of the robust scale (quantised, noise-free ranges have MAD 0)


@dataclass(frozen=True)
class AnchorCalibration:
    """One anchor's calibration: offset (m) with its sd, LOS noise sd (m), ranges used, ranges refused as
    impossible, and the fraction of used ranges trimmed as outliers."""

    anchor_id: str
    offset_m: float
    offset_sd_m: float
    range_sd_m: float
    n_ranges: int
    outlier_fraction: float
    n_impossible: int = 0


@dataclass(frozen=True, eq=False)
class AnchorRanges:
    """The plausible ranges of one anchor in time order: t_ns (N,), range_m (N,); `n_impossible` dropped."""

    t_ns: np.ndarray
    range_m: np.ndarray
    n_impossible: int


def robust_location(x: np.ndarray, n_iter: int = 5, k: float = 3.0) -> tuple[float, float, np.ndarray]:
    """(location, scale, inlier mask) by iterated median / MAD trimming."""
    mask = np.ones(len(x), bool)
    loc, scale = float(np.median(x)), 0.0
    for _ in range(n_iter):
        loc = float(np.median(x[mask]))
        scale = max(MAD_TO_SD * float(np.median(np.abs(x[mask] - loc))), MIN_SCALE_M)
        new = np.abs(x - loc) <= k * scale
        if new.sum() < 10 or np.array_equal(new, mask):
            break
        mask = new
    return loc, scale, mask


def plausible_anchor_ranges(log: SensorLog, cell: Cell) -> dict[str, AnchorRanges]:
    """Every anchor's ranges with the front end's impossible ones removed. Raises `InputError` naming the
    anchor when more than `MAX_IMPOSSIBLE_FRACTION` of its ranges are impossible."""
    max_range_m = max_plausible_range_m(cell)
    t: dict[str, list[int]] = {a.id: [] for a in cell.anchors}
    r: dict[str, list[float]] = {a.id: [] for a in cell.anchors}
    for rec in log.records:
        if isinstance(rec, RangeFrame):
            for anchor_id, value in rec.ranges_m.items():
                if anchor_id in t:
                    t[anchor_id].append(rec.t_ns)
                    r[anchor_id].append(value)
    out = {}
    for anchor_id in t:
        t_ns, raw = np.array(t[anchor_id], dtype=np.int64), np.array(r[anchor_id], dtype=float)
        ok = plausible_range(raw, max_range_m)
        n_bad = int((~ok).sum())
        if n_bad and n_bad > MAX_IMPOSSIBLE_FRACTION * len(raw):
            raise InputError(f"anchor {anchor_id}: {n_bad} of {len(raw)} ranges are impossible (outside "
                             f"0 < r < {max_range_m:.1f} m); real ranging gives about 1 %, more than "
                             f"{100 * MAX_IMPOSSIBLE_FRACTION:.0f} % means a broken or mislabelled range channel",
                             file=log.path)
        out[anchor_id] = AnchorRanges(t_ns[ok], raw[ok], n_bad)
    return out


def check_anchor(anchor_id: str, offset_m: float, residual_sd_m: float, file: str) -> None:
    """Refuse (`InputError`) an offset or a residual spread that no real anchor of this cell produces."""
    if residual_sd_m > MAX_RESIDUAL_SD_M:
        raise InputError(f"anchor {anchor_id}: the residuals spread {residual_sd_m:.2f} m (robust sd; real "
                         f"UWB noise stays below {MAX_RESIDUAL_SD_M} m): the true positions do not fit this "
                         f"anchor's position (a log of another layout, or swapped anchors?)", file=file)
    if abs(offset_m) > MAX_ABS_OFFSET_M:
        raise InputError(f"anchor {anchor_id}: offset {offset_m:+.3f} m is beyond the +-{MAX_ABS_OFFSET_M} m "
                         f"limit (real UWB offsets are 0.15-0.4 m): wrong anchor position, anchor id or cell "
                         f"for this log?", file=file)


def calibrate(log: SensorLog, cell: Cell, block_s: float = 5.0, min_ranges: int = 30) -> list[AnchorCalibration]:
    """Calibrate every anchor of `cell` against the log's motion-capture truth."""
    truth_t, truth_p = log.truth()
    if len(truth_t) < 2:
        raise InputError("calibration needs ground truth (true_x_m, true_y_m, true_z_m columns) or "
                         "still points (--points)", file=log.path)
    ranges = plausible_anchor_ranges(log, cell)
    out = []
    for anchor in cell.anchors:
        ar = ranges[anchor.id]
        p, known = interpolate_truth(ar.t_ns, truth_t, truth_p)
        t_ns, raw, p = ar.t_ns[known], ar.range_m[known], p[known]
        if len(raw) < min_ranges:
            raise InputError(f"anchor {anchor.id}: only {len(raw)} ranges with truth (need {min_ranges})", file=log.path)
        res = raw - np.linalg.norm(p - np.array(anchor.position_m), axis=1)
        offset, sd, inliers = robust_location(res)
        check_anchor(anchor.id, offset, sd, log.path)
        blocks = ((t_ns - t_ns[0]) // int(block_s * 1e9)).astype(int)
        block_offsets = [float(np.median(res[(blocks == b) & inliers]))
                         for b in np.unique(blocks) if ((blocks == b) & inliers).sum() >= 5]
        offset_sd = (float(np.std(block_offsets, ddof=1)) / np.sqrt(len(block_offsets))
                     if len(block_offsets) >= 2 else sd)
        out.append(AnchorCalibration(anchor.id, offset, offset_sd, sd, len(raw), float(1 - inliers.mean()),
                                     ar.n_impossible))
    return out


def calibrated_cell(cell: Cell, cals: list[AnchorCalibration]) -> Cell:
    """`cell` with every calibrated anchor's offset, offset sd and noise sd."""
    return cell.with_offsets({c.anchor_id: (c.offset_m, c.offset_sd_m, c.range_sd_m) for c in cals})
