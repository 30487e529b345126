"""`calibrate`: per-anchor range offsets and noise into a new cell file, from a log with motion-capture
truth or from holds of the tag at surveyed points (`--points`)."""
from __future__ import annotations

from dataclasses import replace

from hrc_localizer.baro_calibration import calibrate_barometer, still_truth, with_tag_offset
from hrc_localizer.calibrate import calibrate, calibrated_cell
from hrc_localizer.cell import load_cell
from hrc_localizer.cli._common import load_inputs, note, output_path
from hrc_localizer.covariance_fit import fit_covariance
from hrc_localizer.frame_fit import check_shift, shifted
from hrc_localizer.still_points import calibrate_still_points, read_points

COMMAND = "calibrate"
HELP = ("estimate per-anchor range offsets (with their sd) and LOS noise from a log with truth, or from "
        "still points (--points); write a new cell file")
DESCRIPTION = HELP + """

With motion capture: the log's true_x_m, true_y_m, true_z_m columns (or an MCAP recording's /truth/hand).
Without: --points POINTS.csv lists holds of the tag at surveyed positions, one row each:
    t_start_s,t_end_s,x_m,y_m,z_m
Windows in which the ranges (or the IMU) say the tag moved are refused. docs/calibration.md describes the
workflow: at least 4 points spread over the working volume, at least 5 s each.
Impossible data is refused with the anchor named: more than 10 % impossible ranges, an offset beyond
+-1 m, a residual spread beyond 0.5 m (the log does not belong to this cell).
With two barometers, the tag barometer's offset against the base one is measured too, against the
truth or the points' heights (barometer.tag_offset_m, written beyond 0.10 m; refused when the height
moves against the truth: barometers swapped). With motion capture the anchor frame is aligned to the
truth's: one shift of every anchor, kept only when it makes the positions on the half of the log it was
not fitted on at least 2 % better. Then the recommended estimator's covariance is checked against the
truth, with offsets
calibrated on one half of the log and checked on the other, both ways: where fewer than 95 % of the ticks
fall inside its 95 % ellipsoid, the cell gets a [covariance] factor that widens it until they do; where
more than 98 % do, one that narrows it (by at most half) to 95 % (docs/calibration.md)."""


def add_arguments(p) -> None:
    p.add_argument("log", help="sensor log (CSV or MCAP recording); with ground truth unless --points is given")
    p.add_argument("--cell", required=True, help="cell file to start from")
    p.add_argument("--points", metavar="POINTS.csv",
                   help="still points (t_start_s,t_end_s,x_m,y_m,z_m): calibrate without motion capture")
    p.add_argument("--out", required=True, help="calibrated cell file to write")


def run(args) -> int:
    load_cell(args.cell)  # cheap checks first: the cell, the points file and the output path
    points = read_points(args.points) if args.points else None
    out = output_path(args.out, "cell file")
    cell, log = load_inputs(args.log, args.cell)
    if points is None:
        baro = calibrate_barometer(log, cell, args.log)  # first: the range fits and the covariance check use it
        cell = with_tag_offset(cell, baro)
        frame, frame_line = check_shift(log, cell)
        if frame is not None:
            cell = shifted(cell, frame.shift_m)
        cals = calibrate(log, cell)
    else:
        frame = frame_line = None
        if len(log.truth()[0]):
            note(f"note: {args.log}: the log's ground truth is not used (calibrating from {args.points})")
        cals, windows = calibrate_still_points(log, cell, points, args.points)
        holds = still_truth([(w.point.t_start_ns, w.point.t_end_ns, w.point.p_m) for w in windows])
        baro = calibrate_barometer(log, cell, args.log, truth=holds)  # (ranges do not depend on it)
        cell = with_tag_offset(cell, baro)
        print(f"{'window (s)':>15s} {'line':>5s} {'ranges':>7s} {'anchors':>7s} {'drift_m':>8s} {'imu_mps2':>9s} {'misfit_m':>9s}")
        for w in windows:
            p = w.point
            drift = f"{w.range_drift_m:.3f}" if w.range_drift_m is not None else "-"
            imu = f"{w.imu_rms_mps2:.2f}" if w.imu_rms_mps2 is not None else "-"
            print(f"{p.t_start_ns * 1e-9:7.2f}-{p.t_end_ns * 1e-9:<7.2f} {p.line:5d} {w.n_ranges:7d} {len(w.anchors):7d} "
                  f"{drift:>8s} {imu:>9s} {w.mismatch_m:9.3f}")
    if baro is not None:
        print(baro.line())
    if frame_line is not None:
        print(frame_line)
    print(f"{'anchor':8s} {'offset_m':>9s} {'sd_m':>7s} {'noise_m':>8s} {'n':>6s} {'outliers':>9s} {'impossible':>10s}")
    for c in cals:
        print(f"{c.anchor_id:8s} {c.offset_m:+9.3f} {c.offset_sd_m:7.3f} {c.range_sd_m:8.3f} {c.n_ranges:6d} "
              f"{100 * c.outlier_fraction:8.1f}% {c.n_impossible:10d}")
    calibrated = calibrated_cell(cell, cals)
    if points is None:  # with motion capture every tick can be checked against the truth
        fit, line = fit_covariance(log, cell, args.log)
        print(line)
        calibrated = replace(calibrated, covariance=fit)
    source = args.log + (f" with still points {args.points}" if points is not None else "")
    header = f"# calibrated by hrc-localizer calibrate from {source}\n"
    if frame is not None:
        header += f"# the anchors are shifted by {frame.shift_m} m from {args.cell}'s positions (docs/calibration.md)\n"
    out.write_text(header + calibrated.to_toml(), encoding="utf-8")
    note(f"wrote {out}")
    return 0
