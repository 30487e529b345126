"""The `real-logs` suite: every estimator on every real recording, scored the way a user works.

For each recording (a `log.csv` with truth and a cell file beside it in the datasets directory) and each
half of it in turn:

1. the *other* half (sensor data and truth) is written as its own CSV and calibrated by `calibrate` into a
   calibrated cell file (`hrc-localizer calibrate HALF.csv --cell CELL --out CAL.toml`);
2. the whole log is localised with that cell (`hrc-localizer locate LOG --cell CAL.toml`): the estimators
   see no truth, and run from the start of the log because a single-barometer height is referenced to the
   log's first second;
3. only the ticks of the half that was not calibrated on are scored.

Each tick is scored exactly once over the two folds, so a recording's row pools both. Truth gaps whose
bounding samples agree within `STILL_MATCH_M` are still phases (a motion-capture system that records only
on change, as in the RCV logs): the truth is held through them, and the still ticks are also reported on
their own (mean error = bias while still). A cell the loader refuses (anchors one above another, say) is
reported as refused with the loader's message: that refusal is the answer a user gets. Anchors on one line, which the
loader accepts only with a room on one side of them, are given the room an integrator would write
(`cell_with_room_for_line`).

Methods: the plain per-epoch fix (2-D Gauss-Newton at a fixed-weight EMA barometric height), `wls`, the
robust EKF alone, and the recommended estimator as `locate` builds it. Metrics come from
`benchmark.metrics` (independent of `evaluate`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from hrc_localizer.benchmark import metrics as bm
from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.frontend import FrontendParams
from hrc_localizer.height import HeightParams

DEFAULT_DATASETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
STILL_MATCH_M = 0.01      # truth samples bounding a gap within this distance: the tag sat still through it
STILL_MIN_GAP_S = 1.0     # only truth gaps at least this long are still phases (shorter ones are dropouts)
STILL_FILL_STEP_S = 0.05  # held truth inserted at this step inside a still phase
PLAIN_EMA_WEIGHT = HeightParams().w_slow   # the plain reference's fixed EMA weight (per 20 Hz sample)
PLAIN_FRONTEND = FrontendParams(height=HeightParams(dynamic=False))
OVER_M = 0.3              # the "ticks above 0.3 m" threshold of the targets

# (name, what it is): the table's rows
METHODS = (("plain", "per-epoch 2-D Gauss-Newton at a fixed-weight (0.05) EMA barometric height"),
           ("wls", "our wls: Gauss-Newton at the dynamic-EMA fused height"),
           ("robust-ekf", "the robust EKF alone"),
           ("recommended", "what `locate` runs by default"))

# An estimator for a cell and the front-end parameters it runs with.
MethodSpec = tuple[Callable[[Cell], object], FrontendParams]


@dataclass(frozen=True)
class Recording:
    """One real log with one cell layout. `group` names the log: layouts of one log leave together in
    leave-one-recording-out."""

    name: str
    group: str
    log_path: Path
    cell_path: Path


def discover(datasets_dir: str | Path = DEFAULT_DATASETS) -> list[Recording]:
    """Every `log.csv` under `datasets_dir` with the cell files beside it (`cell.toml`, `cell-*.toml`)."""
    root = Path(datasets_dir)
    if not root.is_dir():
        raise InputError("no datasets directory", file=root)
    out = []
    for log in sorted(root.rglob("log.csv")):
        group = log.parent.relative_to(root).as_posix()
        cells = sorted(log.parent.glob("cell.toml")) + sorted(log.parent.glob("cell-*.toml"))
        for cell in cells:
            name = group if cell.name == "cell.toml" else f"{group}/{cell.stem}"
            out.append(Recording(name, group, log, cell))
    if not out:
        raise InputError("no log.csv with a cell file beside it", file=root)
    return out


def fill_still_gaps(truth_t_ns: np.ndarray, truth_p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """Truth with still phases filled (module docstring): (t_ns, p_m, [(start_ns, end_ns) of each phase])."""
    t, p = np.asarray(truth_t_ns, np.int64), np.asarray(truth_p_m, float)
    step = int(STILL_FILL_STEP_S * 1e9)
    ts, ps, phases = [t], [p], []
    for i in np.flatnonzero(np.diff(t) >= STILL_MIN_GAP_S * 1e9):
        if np.linalg.norm(p[i + 1] - p[i]) <= STILL_MATCH_M:
            inner = np.arange(t[i] + step, t[i + 1], step, dtype=np.int64)
            ts.append(inner)
            ps.append(np.repeat(p[i][None], len(inner), axis=0))
            phases.append((int(t[i]), int(t[i + 1])))
    t_all, p_all = np.concatenate(ts), np.concatenate(ps)
    order = np.argsort(t_all, kind="stable")
    return t_all[order], p_all[order], phases


@dataclass
class Fold:
    """Calibrated on one half, scored on the other: `cell` is the calibrated cell, [t0_ns, t1_ns) the
    scored window; `calibration_csv` / `calibrated_cell` the files a user would have (when written)."""

    calibrated_on: str
    scored_on: str
    cell: Cell
    t0_ns: int
    t1_ns: int
    calibration_csv: Path | None = None
    calibrated_cell: Path | None = None
    anchor_frame: str = ""  # what `frame_fit.check_shift` measured and chose on the calibration half


@dataclass
class Prepared:
    """A recording ready to localise: its sensor records, (still-filled) truth, still phases and folds."""

    recording: Recording
    records: list
    truth_t_ns: np.ndarray
    truth_p_m: np.ndarray
    still: list[tuple[int, int]]
    folds: list[Fold]
    duration_s: float
    has_imu: bool
    barometers: str


@dataclass
class Refused:
    recording: Recording
    reason: str


ROOM_DEPTH_M = 6.0   # the room added to a cell whose anchors stand on one line: this deep from the line,
ROOM_MARGIN_M = 2.0  # this far past the line's ends, 0-3 m high


def cell_with_room_for_line(rec: Recording) -> Cell:
    """The recording's cell with the `[room]` box an integrator would write from the floor plan when the
    anchors stand on one line (a wall): ROOM_DEPTH_M deep on the side of the line the tag is on. The side is
    the one bit it takes from the truth (the median true position): the datasets' cell files give no room."""
    import csv
    import tomllib

    from hrc_localizer.cell import parse_cell
    text = rec.cell_path.read_text(encoding="utf-8")
    a = np.array([v["position_m"] for v in tomllib.loads(text)["anchors"].values()], float)
    with open(rec.log_path, encoding="utf-8") as f:
        rows = csv.DictReader(line for line in f if not line.startswith("#"))
        truth = np.array([[float(r["true_x_m"]), float(r["true_y_m"])] for r in rows if r.get("true_x_m")])
    if len(truth) == 0:
        raise InputError("no truth to tell the side of the anchors' line", file=rec.log_path)
    lo, hi = a.min(axis=0), a.max(axis=0)
    across = int(np.argmin(hi[:2] - lo[:2]))  # the horizontal axis the line runs across
    along = 1 - across
    room_lo, room_hi = [0.0, 0.0, 0.0], [0.0, 0.0, 3.0]
    room_lo[along], room_hi[along] = lo[along] - ROOM_MARGIN_M, hi[along] + ROOM_MARGIN_M
    if np.median(truth[:, across]) < a[:, across].mean():
        room_lo[across], room_hi[across] = lo[across] - ROOM_DEPTH_M, lo[across]
    else:
        room_lo[across], room_hi[across] = hi[across], hi[across] + ROOM_DEPTH_M
    room = f"\n[room]\nmin_m = {[round(float(v), 3) for v in room_lo]}\nmax_m = {[round(float(v), 3) for v in room_hi]}\n"
    return parse_cell(text + room, f"{rec.cell_path} + [room] on the tag's side")


def prepare(rec: Recording, work_dir: str | Path | None = None) -> Prepared | Refused:
    """Load, split and calibrate one recording. With `work_dir`, the calibration halves and the calibrated
    cells are written there (what a user would run `calibrate` on and `locate` with)."""
    from firmware_io.records import TruthSample
    from hrc_localizer.baro_calibration import calibrate_barometer, with_tag_offset
    from hrc_localizer.calibrate import calibrate, calibrated_cell
    from hrc_localizer.cell import load_cell
    from hrc_localizer.covariance_fit import fit_covariance
    from hrc_localizer.frame_fit import check_shift, shifted
    from hrc_localizer.sensor_log import SensorLog, read_sensor_log, write_sensor_log

    try:
        cell0 = load_cell(rec.cell_path)
    except InputError as exc:
        if exc.key != "anchors" or "add a [room]" not in exc.problem:
            return Refused(rec, str(exc))
        try:
            cell0 = cell_with_room_for_line(rec)
        except InputError as exc2:
            return Refused(rec, f"{exc}; with a room on the tag's side: {exc2}")
    try:
        log = read_sensor_log(rec.log_path, cell0)
    except InputError as exc:
        return Refused(rec, str(exc))
    tt, tp = log.truth()
    if len(tt) < 2:
        return Refused(rec, f"{rec.log_path}: no ground truth to score against")
    t_mid = int((int(tt[0]) + int(tt[-1])) // 2)
    t_start, t_end = int(log.records[0].t_ns), int(log.records[-1].t_ns) + 1
    halves = {"first half": (t_start, t_mid), "second half": (t_mid, t_end)}
    folds = []
    out = Path(work_dir) / rec.name if work_dir is not None else None
    for cal_name, score_name in (("first half", "second half"), ("second half", "first half")):
        c0, c1 = halves[cal_name]
        part = tuple(r for r in log.records if c0 <= r.t_ns < c1)
        cal_log = SensorLog(log.path, part, log.anchor_ids, (), log.has_tag_baro, log.has_base_baro, log.has_imu)
        csv_path = cell_path = None
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            tag = cal_name.split()[0]
            csv_path, cell_path = out / f"calibration-{tag}-half.csv", out / f"cell-calibrated-on-{tag}-half.toml"
            write_sensor_log(csv_path, part, anchor_ids=log.anchor_ids,
                             comments=[f"{cal_name} of {rec.log_path.name} ({rec.name}): calibration data"])
            cal_log = read_sensor_log(csv_path, cell0)
        try:
            base = with_tag_offset(cell0, calibrate_barometer(cal_log, cell0, str(csv_path or cal_name)))
            frame, frame_line = check_shift(log, base, (c0, c1))
            if frame is not None:
                base = shifted(base, frame.shift_m)
            cals = calibrate(cal_log, base)
        except InputError as exc:
            return Refused(rec, f"calibration on the {cal_name} failed: {exc}")
        cell = calibrated_cell(base, cals)
        # cross-validated within the calibration half; the estimator runs from the log's start, as scored
        fit, _line = fit_covariance(log, base, csv_path.name if csv_path is not None else cal_name, (c0, c1))
        cell = replace(cell, covariance=fit)
        if cell_path is not None:
            cell_path.write_text(f"# calibrated on the {cal_name} of {rec.log_path}\n" + cell.to_toml(), encoding="utf-8")
        folds.append(Fold(cal_name, score_name, cell, *halves[score_name], csv_path, cell_path, frame_line))
    ft, fp, still = fill_still_gaps(tt, tp)
    baros = "dual" if log.has_base_baro else ("single" if log.has_tag_baro else "none")
    return Prepared(rec, [r for r in log.records if not isinstance(r, TruthSample)], ft, fp, still, folds,
                    (t_end - t_start) * 1e-9, log.has_imu, baros)


@dataclass
class Scored:
    """Per-tick results of one method on one recording (both folds pooled): error vectors (K, 3),
    squared Mahalanobis distances (K,), still mask (K,), statuses (K,) and per-fold summaries."""

    err_m: np.ndarray
    m2: np.ndarray
    still: np.ndarray
    status: np.ndarray
    folds: list[dict] = field(default_factory=list)
    description: str = ""
    notes: dict[str, int] = field(default_factory=dict)


def _in_phases(t_ns: np.ndarray, phases: list[tuple[int, int]]) -> np.ndarray:
    m = np.zeros(len(t_ns), bool)
    for a, b in phases:
        m |= (t_ns > a) & (t_ns < b)
    return m


def run_method(prep: Prepared, spec: MethodSpec) -> Scored:
    """Localise the whole log once per fold with `spec` and score the fold's window."""
    from hrc_localizer.pipeline import localize
    make, frontend = spec
    errs, m2s, stills, stats, folds = [], [], [], [], []
    description, notes = "", {}
    for fold in prep.folds:
        est = make(fold.cell, fold) if getattr(make, "per_fold", False) else make(fold.cell)
        if isinstance(est, tuple):  # (estimator, description) as recommended_estimator returns it
            est, description = est
        out = localize(prep.records, fold.cell, est, frontend_params=frontend)
        t = np.array([e.t_ns for e in out], dtype=np.int64)
        win = (t >= fold.t0_ns) & (t < fold.t1_ns)
        p = np.array([e.p_m for e in out], float).reshape(-1, 3)[win]
        c = np.array([e.cov_m2 for e in out], float).reshape(-1, 3, 3)[win]
        status = np.array([str(e.status) for e in out])[win]
        for e in out:
            if e.reason and ("re-anchored" in e.reason or " not used:" in e.reason):
                key = "re-anchored" if "re-anchored" in e.reason else "learned model not used"
                notes[key] = notes.get(key, 0) + 1
        t = t[win]
        err, ok = bm.scored_errors(t, p, prep.truth_t_ns, prep.truth_p_m)
        m2 = bm.mahalanobis2(err, c[ok])
        st = _in_phases(t[ok], prep.still)
        errs.append(err); m2s.append(m2); stills.append(st); stats.append(status[ok])
        folds.append({"calibrated_on": fold.calibrated_on, "scored_on": fold.scored_on,
                      **bm.summary(err, m2), "over_0_3m": _over(err, 0)})
    return Scored(np.concatenate(errs), np.concatenate(m2s), np.concatenate(stills), np.concatenate(stats),
                  folds, description, notes)


def _over(err: np.ndarray, n_missing: int) -> float:
    n = np.sqrt(np.sum(err * err, axis=1))
    total = len(n) + n_missing
    return float(((n > OVER_M).sum() + n_missing) / total) if total else float("nan")


def summarise(s: Scored) -> dict:
    """Pooled headline numbers of one method on one recording (and the still phases on their own)."""
    out = {**bm.summary(s.err_m, s.m2), "over_0_3m": _over(s.err_m, 0),
           "status_fraction": {k: float(np.mean(s.status == k)) for k in ("ok", "degraded", "lost")},
           "folds": s.folds, "notes": s.notes}
    if s.still.any():
        e = s.err_m[s.still]
        out["still"] = {"n": int(len(e)), "mean_error_m": [float(v) for v in e.mean(axis=0)],
                        "horizontal_bias_m": float(np.hypot(*e[:, :2].mean(axis=0))),
                        **{k: v for k, v in bm.summary(e, s.m2[s.still]).items() if k in ("rmse_3d_m", "p95_m", "coverage_95")}}
    return out


def default_specs() -> dict[str, MethodSpec]:
    """The table's methods as `locate` would build them."""
    from hrc_localizer.methods import make_estimator
    from hrc_localizer.methods import recommended_estimator
    return {"plain": (lambda c: make_estimator("wls", c), PLAIN_FRONTEND),
            "wls": (lambda c: make_estimator("wls", c), FrontendParams()),
            "robust-ekf": (lambda c: make_estimator("robust-ekf", c), FrontendParams()),
            "recommended": (lambda c: recommended_estimator(c), FrontendParams())}


class OwnModel:
    """The recommended estimator with a Geo-LSTM trained on the fold's calibration half alone (the user's
    own recording; its last quarter validates, by time), as `train --log CAL.csv --scenarios none` then
    `locate --model` would run it. Needs the calibration files (a work directory) and PyTorch."""

    per_fold = True

    def __init__(self, epochs: int = 100, seed: int = 0) -> None:
        self.epochs, self.seed = epochs, seed

    def __call__(self, cell: Cell, fold: Fold):
        from hrc_localizer.learned import training as tr
        from hrc_localizer.methods import recommended_estimator
        if fold.calibration_csv is None:
            raise InputError("own models need the calibration files: give a work (output) directory")
        out = fold.calibration_csv.with_name(fold.calibration_csv.stem.replace("calibration", "geo-lstm") + ".onnx")
        plan = tr.DataPlan(scenarios=(), train_seeds=(), val_seeds=(), logs=(str(fold.calibration_csv),))
        data = tr.build_dataset(cell, plan)
        tr.train_model(cell, data, "geo-lstm", out, epochs=self.epochs, seed=self.seed)
        return recommended_estimator(cell, out)


# --- targets ----------------------------------------------------------------------------------------------

HIGH_P95_M = 0.2          # where the plain fix's P95 is above this, the recommended must beat it by
BIG_GAIN = 0.25           # ... 25 % (RMSE and P95), elsewhere by
SMALL_GAIN = 0.15         # ... 15 %
MAX_OVER_FRACTION = 0.01  # at most 1 % of ticks above 0.3 m
COVERAGE_BAND = (0.90, 0.98)


def check_targets(rows: dict[str, dict], method: str = "recommended") -> list[dict]:
    """The issue's targets for one recording: [{"target", "value", "pass"}]."""
    r, plain, wls = rows[method], rows["plain"], rows["wls"]
    gain = BIG_GAIN if plain["p95_m"] > HIGH_P95_M else SMALL_GAIN
    out = []
    for key, label in (("rmse_3d_m", "RMSE"), ("p95_m", "P95")):
        v = 1.0 - r[key] / plain[key]
        out.append({"target": f"{label} >= {gain:.0%} below the plain fix", "value": v, "pass": bool(v >= gain)})
    out.append({"target": "RMSE not above wls", "value": r["rmse_3d_m"] / wls["rmse_3d_m"],
                "pass": bool(r["rmse_3d_m"] <= wls["rmse_3d_m"])})
    out.append({"target": f"<= {MAX_OVER_FRACTION:.0%} of ticks above {OVER_M} m", "value": r["over_0_3m"],
                "pass": bool(r["over_0_3m"] <= MAX_OVER_FRACTION)})
    cov = r.get("coverage_95", float("nan"))
    out.append({"target": f"95 % coverage in [{COVERAGE_BAND[0]:.2f}, {COVERAGE_BAND[1]:.2f}]", "value": cov,
                "pass": bool(COVERAGE_BAND[0] <= cov <= COVERAGE_BAND[1])})
    return out


# --- the suite ----------------------------------------------------------------------------------------------

@dataclass
class RealLogsResult:
    recordings: list[dict]      # per recording: name, facts, rows {method: summary}, targets, description
    refused: list[dict]         # per refused recording: name, reason


def run_real_logs(datasets_dir: str | Path = DEFAULT_DATASETS, work_dir: str | Path | None = None,
                  specs: dict[str, MethodSpec] | None = None, only: Sequence[str] = (),
                  progress: Callable[[str], None] | None = None, own_model_epochs: int = 0) -> RealLogsResult:
    """Every recording under `datasets_dir` (or those named in `only`) with every method of `specs`;
    with `own_model_epochs`, also the recommended estimator with a model trained on each calibration half."""
    specs = dict(specs or default_specs())
    if own_model_epochs:
        specs["recommended+own-model"] = (OwnModel(own_model_epochs), FrontendParams())
    recs = [r for r in discover(datasets_dir) if not only or r.name in only or r.group in only]
    out, refused = [], []
    for rec in recs:
        if progress:
            progress(rec.name)
        prep = prepare(rec, work_dir)
        if isinstance(prep, Refused):
            refused.append({"name": rec.name, "reason": prep.reason})
            continue
        rows, descriptions, scored = {}, {}, {}
        for name, spec in specs.items():
            s = run_method(prep, spec)
            scored[name] = s
            rows[name] = summarise(s)
            descriptions[name] = s.description
        entry = {"name": rec.name, "log": str(rec.log_path), "cell": str(rec.cell_path),
                 "duration_s": prep.duration_s, "imu": prep.has_imu, "barometers": prep.barometers,
                 "anchors": len(prep.folds[0].cell.anchors), "still_s": sum(b - a for a, b in prep.still) * 1e-9,
                 "rows": rows, "descriptions": descriptions,
                 "covariance_factors": {f.calibrated_on: f.cell.covariance.factor if f.cell.covariance else None
                                        for f in prep.folds},
                 "anchor_frame": {f.calibrated_on: f.anchor_frame for f in prep.folds},
                 "files": [{"calibration_csv": str(f.calibration_csv), "calibrated_cell": str(f.calibrated_cell),
                            "scored_on": f.scored_on} for f in prep.folds if f.calibration_csv is not None]}
        if {"plain", "wls", "recommended"} <= set(rows):
            entry["targets"] = check_targets(rows)
        out.append(entry)
    return RealLogsResult(out, refused)


# --- report -------------------------------------------------------------------------------------------------

def _f(x, fmt="{:.3f}") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def table_lines(res: RealLogsResult) -> list[str]:
    """Markdown: one table per recording, its targets, and the refused recordings."""
    lines = []
    for r in res.recordings:
        facts = (f"{r['duration_s']:.0f} s, {r['anchors']} anchors, {'IMU' if r['imu'] else 'no IMU'}, "
                 f"{r['barometers']} barometer(s)" + (f", still {r['still_s']:.0f} s" if r["still_s"] else ""))
        lines += [f"#### {r['name']} ({facts})", "",
                  "| method | 3D RMSE | x | y | z | P95 | >0.3 m | cov95 | still bias | ok / degraded / lost |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for m, row in r["rows"].items():
            still = row.get("still", {}).get("horizontal_bias_m")
            sf = row["status_fraction"]
            lines.append(f"| {m} | {_f(row['rmse_3d_m'])} | {_f(row['rmse_x_m'])} | {_f(row['rmse_y_m'])} | "
                         f"{_f(row['rmse_z_m'])} | {_f(row['p95_m'])} | {_f(100 * row['over_0_3m'], '{:.1f} %')} | "
                         f"{_f(row.get('coverage_95'), '{:.2f}')} | {_f(still)} | "
                         f"{sf['ok']:.2f} / {sf['degraded']:.2f} / {sf['lost']:.2f} |")
        lines.append("")
        for t in r.get("targets", []):
            v = t["value"]
            shown = _f(v, "{:.2f}") if "coverage" in t["target"] or "wls" in t["target"] else (
                _f(100 * v, "{:.1f} %") if "ticks" in t["target"] else _f(100 * v, "{:+.1f} %"))
            lines.append(f"- {'PASS' if t['pass'] else 'FAIL'} {t['target']}: {shown}")
        desc = r["descriptions"].get("recommended")
        if desc:
            lines.append(f"- recommended = {desc}")
        factors = r.get("covariance_factors", {})
        if any(factors.values()):
            lines.append("- covariance factor `calibrate` fitted (applied to recommended only): " + ", ".join(
                f"calibrated on the {half} {'x%.4g' % f if f else 'none'}" for half, f in factors.items()))
        for half, frame in r.get("anchor_frame", {}).items():
            lines.append(f"- calibrated on the {half}: {frame}")
        notes = r["rows"].get("recommended", {}).get("notes")
        if notes:
            lines.append("- recommended: " + ", ".join(f"{k} on {v} ticks" for k, v in notes.items()))
        lines.append("")
    for r in res.refused:
        lines += [f"#### {r['name']}: refused", "", f"- {r['reason']}", ""]
    return lines


def write_outputs(out_dir: str | Path, res: RealLogsResult, command: str = "") -> dict[str, Path]:
    """results.json (every number, per fold too) and table.md into `out_dir`."""
    import json
    from datetime import datetime, timezone

    from hrc_localizer.benchmark.report import git_state, json_safe, versions
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    doc = {"suite": "real-logs", "command": command, "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "versions": versions(), "git": git_state(), "methods": dict(METHODS),
           "protocol": "calibrate on one half, locate the whole log, score the other half; both folds pooled",
           "recordings": res.recordings, "refused": res.refused}
    (d / "results.json").write_text(json.dumps(json_safe(doc), indent=1) + "\n", encoding="utf-8")
    head = ["### Benchmark `real-logs`", "", f"Command: `{command}`" if command else "", "",
            "Each recording: calibrated on one half, the whole log localised, the other half scored; both folds "
            "pooled (every tick scored once). The files a user would have (calibration halves, calibrated "
            "cells) are in the output directory.", ""]
    (d / "table.md").write_text("\n".join(head + table_lines(res)) + "\n", encoding="utf-8")
    return {"results": d / "results.json", "table": d / "table.md"}
