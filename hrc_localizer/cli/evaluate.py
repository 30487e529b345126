"""`evaluate`: accuracy and covariance consistency of an estimate CSV against a log with truth."""
from __future__ import annotations

import json

from hrc_localizer.errors import InputError
from hrc_localizer.estimate_csv import read_estimates
from hrc_localizer.evaluate import metrics
from hrc_localizer.sensor_log import read_sensor_log

COMMAND = "evaluate"
HELP = "3D/per-axis RMSE, median, IQR, P95, P99, max, fraction > 0.3 m and 95-percent covariance coverage"
DESCRIPTION = HELP + """

coverage_95 is the fraction of scored ticks whose squared Mahalanobis error (error^T cov^-1 error) is at
most 7.81, the 95 % quantile of chi-square with 3 degrees of freedom: 0.95 for a consistent covariance.
Ticks without a position (status lost, NaN) count as failures in frac_over_0_3m."""

ROWS = [("rmse_3d_m", "3D RMSE"), ("rmse_x_m", "RMSE x"), ("rmse_y_m", "RMSE y"), ("rmse_z_m", "RMSE z"),
        ("median_m", "median"), ("iqr_m", "IQR"), ("p95_m", "P95"), ("p99_m", "P99"), ("max_m", "max")]


def add_arguments(p) -> None:
    p.add_argument("estimates", help="estimate CSV written by `locate`")
    p.add_argument("--truth", required=True, help="sensor log with true_x_m, true_y_m, true_z_m columns")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")


def run(args) -> int:
    track = read_estimates(args.estimates)
    log = read_sensor_log(args.truth, None, require_ranges=False)
    truth_t, truth_p = log.truth()
    if len(truth_t) == 0:
        raise InputError("no ground truth (true_x_m, true_y_m, true_z_m) in this log", file=args.truth)
    m = metrics(track, truth_t, truth_p)
    if "error" in m:
        raise InputError(m["error"] + " (do the estimate and truth times overlap?)", file=args.estimates)
    if args.json:
        print(json.dumps(m))
        return 0
    print(f"{args.estimates}: {m['n_scored']} of {m['n_ticks']} ticks scored")
    for key, label in ROWS:
        print(f"  {label:10s} {m[key]:.3f} m")
    print(f"  {'> 0.3 m':10s} {100 * m['frac_over_0_3m']:.1f} % of ticks")
    print(f"  {'coverage':10s} {m['coverage_95']:.3f} (95 % ellipsoid; 0.95 is consistent)")
    print("  status     " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in m["status_fraction"].items()))
    return 0
