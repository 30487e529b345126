"""`evaluate`: accuracy and covariance consistency of an estimate CSV against a log with truth."""
from __future__ import annotations

import json

import numpy as np

from hrc_localizer.cli._common import is_mcap, note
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
    p.add_argument("--truth", required=True, help="sensor log with true_x_m, true_y_m, true_z_m columns, or an MCAP "
                   "recording with /truth/hand")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")


def _truth(path: str):
    if is_mcap(path):
        from hrc_localizer.runtime.recording import RecordingInfo, read_messages, recording_loss
        info = RecordingInfo()
        try:
            _, msgs = read_messages(path, {"/truth/hand"}, validate_crcs=True, info=info)
        except Exception as exc:  # noqa: BLE001 - an unreadable recording
            raise InputError(f"cannot read MCAP recording ({type(exc).__name__}: {exc})", file=path) from None
        loss = recording_loss(info)
        if loss:
            note(f"warning: {path}: {loss}")
        rows = [(int(m["t_ns"]), m["p_m"]) for _, _, _, m in msgs]
        rows.sort(key=lambda r: r[0])
        return (np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows], dtype=float).reshape(-1, 3))
    return read_sensor_log(path, None, require_ranges=False).truth()


def _span(t_ns: np.ndarray) -> str:
    return f"{t_ns.min() * 1e-9:.2f}-{t_ns.max() * 1e-9:.2f} s"


def run(args) -> int:
    if is_mcap(args.estimates):
        raise InputError("is an MCAP recording, not an estimate CSV: run `hrc-localizer locate` on it first "
                         "(--out est.csv) and evaluate that", file=args.estimates)
    track = read_estimates(args.estimates)
    truth_t, truth_p = _truth(args.truth)
    if len(truth_t) == 0:
        raise InputError("no ground truth (true_x_m, true_y_m, true_z_m) in this log", file=args.truth)
    if track.t_ns.max() < truth_t.min() or track.t_ns.min() > truth_t.max():
        raise InputError(f"the estimates ({_span(track.t_ns)}) and the truth in {args.truth} ({_span(truth_t)}) "
                         f"do not overlap in time: were they recorded together?", file=args.estimates)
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
