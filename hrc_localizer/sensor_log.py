"""The CSV sensor log (docs/formats.md section 2) <-> a time-ordered stream of firmware_io records.

Reading validates every row and raises `InputError` naming the file, the line and the column. Range
columns of anchors that are not in the cell are ignored and listed in `SensorLog.ignored_columns`. A UTF-8
byte-order mark (spreadsheet exports write one) is skipped.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorRecord, TruthSample
from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError

ACC = ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2")
GYRO = ("gyro_x_radps", "gyro_y_radps", "gyro_z_radps")
QUAT = ("quat_w", "quat_x", "quat_y", "quat_z")
TRUTH = ("true_x_m", "true_y_m", "true_z_m")
FIXED_COLUMNS = {"t_s", "p_tag_pa", "p_base_pa", "temp_tag_c", "temp_base_c", *ACC, *GYRO, *QUAT, *TRUTH}
GROUPS = {"acc": ACC, "gyro": GYRO, "quat": QUAT, "true": TRUTH}
MAX_ABS_TIME_S = 9.2e9  # times are int64 nanoseconds: +-9.22e9 s (292 years) is all they can hold


@dataclass(frozen=True, eq=False)
class SensorLog:
    """A parsed sensor log: `records` in time order (TruthSample included), the anchors that have range
    columns, and what else the log holds."""

    path: str
    records: tuple[SensorRecord, ...]
    anchor_ids: tuple[str, ...]
    ignored_columns: tuple[str, ...]
    has_tag_baro: bool
    has_base_baro: bool
    has_imu: bool

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """(t_ns (N,), p_m (N, 3)) of the truth samples; empty arrays when the log has none."""
        rows = [r for r in self.records if isinstance(r, TruthSample)]
        return (np.array([r.t_ns for r in rows], dtype=np.int64),
                np.array([r.p_m for r in rows], dtype=float).reshape(-1, 3))

    def sensor_records(self) -> list[SensorRecord]:
        return [r for r in self.records if not isinstance(r, TruthSample)]


def seconds_to_ns(t_s: float) -> int:
    """A time in seconds as int nanoseconds; ValueError beyond +-`MAX_ABS_TIME_S`."""
    if not abs(t_s) <= MAX_ABS_TIME_S:
        raise ValueError(f"time {t_s!r} s is beyond +-{MAX_ABS_TIME_S:.3g} s (int64 nanoseconds)")
    return int(round(t_s * 1e9))


def read_sensor_log(path: str | Path, cell: Cell | None = None, require_ranges: bool = True) -> SensorLog:
    """Parse a CSV sensor log. With a cell, range columns of unknown anchors are ignored (and reported),
    and a log without ranges for the cell's anchors is rejected."""
    path = Path(path)
    try:
        f = path.open(newline="", encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("no such sensor log", file=path) from None
    except IsADirectoryError:
        raise InputError("is a directory, not a sensor log", file=path) from None
    with f:
        try:
            return _parse(path, f, cell, require_ranges)
        except UnicodeDecodeError:
            raise InputError("not a UTF-8 text file", file=path) from None


def _parse(path: Path, f, cell: Cell | None, require_ranges: bool) -> SensorLog:
    line_no = 0
    header: list[str] | None = None
    for raw in f:
        line_no += 1
        if raw.lstrip().startswith("#") or not raw.strip():
            continue
        header = next(csv.reader([raw]))
        break
    if header is None:
        raise InputError("empty sensor log (no header row)", file=path)
    header = [h.strip() for h in header]
    header_line = line_no
    if "t_s" not in header:
        raise InputError("the header has no 't_s' column", file=path, line=header_line)
    seen: set[str] = set()
    for col in header:
        if col in seen:
            raise InputError("duplicate column", file=path, line=header_line, column=col)
        seen.add(col)
        if col not in FIXED_COLUMNS and not (col.startswith("range_") or col.startswith("rssi_")) or col in ("range_", "rssi_"):
            raise InputError("unknown column name (see docs/formats.md section 2.2)", file=path, line=header_line, column=col)
    for group, cols in GROUPS.items():
        present = [c for c in cols if c in seen]
        if present and len(present) != len(cols):
            missing = [c for c in cols if c not in seen]
            raise InputError(f"'{group}' columns come together; missing {', '.join(missing)}", file=path, line=header_line)

    col_index = {c: i for i, c in enumerate(header)}
    log_anchors = [c[len("range_"):] for c in header if c.startswith("range_")]
    wanted = set(cell.anchor_ids) if cell is not None else set(log_anchors)
    anchors = [a for a in log_anchors if a in wanted]
    ignored = [f"range_{a}" for a in log_anchors if a not in wanted]
    ignored += [c for c in header if c.startswith("rssi_") and c[len("rssi_"):] not in wanted]
    if cell is not None and not anchors:
        raise InputError(f"no range columns for the cell's anchors (expected some of "
                         f"{', '.join('range_' + a for a in cell.anchor_ids)}): no usable UWB sensor", file=path)
    range_cols = [(a, col_index[f"range_{a}"], col_index.get(f"rssi_{a}")) for a in anchors]
    t_col = col_index["t_s"]
    idx = {c: col_index[c] for c in FIXED_COLUMNS if c in col_index}

    records: list[SensorRecord] = []
    last_t = -math.inf
    reader = csv.reader(f)
    n_cols = len(header)
    for row in reader:
        line_no += 1
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if row[0].lstrip().startswith("#"):
            continue
        if len(row) != n_cols:
            raise InputError(f"row has {len(row)} fields, the header has {n_cols}", file=path, line=line_no)

        def num(i: int, col: str) -> float | None:
            cell_text = row[i].strip()
            if not cell_text:
                return None
            try:
                v = float(cell_text)
            except ValueError:
                raise InputError(f"{cell_text!r} is not a number", file=path, line=line_no, column=col) from None
            if not math.isfinite(v):
                raise InputError(f"{cell_text!r} is not a finite number", file=path, line=line_no, column=col)
            return v

        t_s = num(t_col, "t_s")
        if t_s is None:
            raise InputError("empty t_s", file=path, line=line_no, column="t_s")
        if t_s < last_t:
            raise InputError(f"time goes backwards ({t_s} after {last_t})", file=path, line=line_no, column="t_s")
        last_t = t_s
        try:
            t_ns = seconds_to_ns(t_s)
        except ValueError as exc:
            raise InputError(str(exc), file=path, line=line_no, column="t_s") from None

        ranges, rssi = {}, {}
        for a, ri, si in range_cols:
            r = num(ri, f"range_{a}")
            if r is not None:
                ranges[a] = r
                if si is not None:
                    s = num(si, f"rssi_{a}")
                    if s is not None:
                        rssi[a] = s
        if ranges:
            records.append(RangeFrame(t_ns, ranges, rssi))
        for loc in ("tag", "base"):
            pc = f"p_{loc}_pa"
            if pc in idx:
                p = num(idx[pc], pc)
                if p is not None:
                    if p <= 0:
                        raise InputError(f"pressure must be positive, got {p}", file=path, line=line_no, column=pc)
                    tc = f"temp_{loc}_c"
                    records.append(BaroSample(t_ns, loc, p, num(idx[tc], tc) if tc in idx else None))
        group_vals = {}
        for group, cols in GROUPS.items():
            if cols[0] not in idx:
                continue
            vals = [num(idx[c], c) for c in cols]
            if all(v is None for v in vals):
                continue
            if any(v is None for v in vals):
                missing = next(c for c, v in zip(cols, vals) if v is None)
                raise InputError(f"'{group}' values come together; this one is empty", file=path, line=line_no, column=missing)
            group_vals[group] = tuple(vals)
        if "acc" in group_vals:
            records.append(ImuSample(t_ns, group_vals["acc"], group_vals.get("gyro"), group_vals.get("quat")))
        elif "gyro" in group_vals or "quat" in group_vals:
            raise InputError("gyro/quaternion without acceleration in the same row", file=path, line=line_no)
        if "true" in group_vals:
            records.append(TruthSample(t_ns, group_vals["true"]))

    sensors = [r for r in records if not isinstance(r, TruthSample)]
    if require_ranges and not any(isinstance(r, RangeFrame) for r in sensors):
        raise InputError("the log holds no UWB ranges for the cell's anchors: no sensor can produce an estimate", file=path)
    return SensorLog(
        path=str(path), records=tuple(records), anchor_ids=tuple(anchors), ignored_columns=tuple(ignored),
        has_tag_baro=any(isinstance(r, BaroSample) and r.location == "tag" for r in sensors),
        has_base_baro=any(isinstance(r, BaroSample) and r.location == "base" for r in sensors),
        has_imu=any(isinstance(r, ImuSample) for r in sensors),
    )


# --- writing ---------------------------------------------------------------------------------------------

def write_sensor_log(path: str | Path, records: Iterable[SensorRecord], *, anchor_ids: Sequence[str],
                     comments: Sequence[str] = ()) -> None:
    """Write records (time-ordered) as a CSV sensor log, one row per record; columns only for the sensors
    present. Ranges to 0.1 mm, pressures to 0.01 Pa, times to 1 us."""
    records = list(records)
    has = lambda pred: any(pred(r) for r in records)  # noqa: E731
    cols = ["t_s"] + [f"range_{a}" for a in anchor_ids]
    if has(lambda r: isinstance(r, RangeFrame) and r.rssi_dbm):
        cols += [f"rssi_{a}" for a in anchor_ids]
    for loc in ("tag", "base"):
        if has(lambda r: isinstance(r, BaroSample) and r.location == loc):
            cols.append(f"p_{loc}_pa")
            if has(lambda r: isinstance(r, BaroSample) and r.location == loc and r.temp_c is not None):
                cols.append(f"temp_{loc}_c")
    if has(lambda r: isinstance(r, ImuSample)):
        cols += ACC
        if has(lambda r: isinstance(r, ImuSample) and r.gyro_radps is not None):
            cols += GYRO
        if has(lambda r: isinstance(r, ImuSample) and r.quat_wxyz is not None):
            cols += QUAT
    if has(lambda r: isinstance(r, TruthSample)):
        cols += TRUTH
    pos = {c: i for i, c in enumerate(cols)}

    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as f:
        for c in comments:
            f.write(f"# {c}\n")
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for r in records:
            row = [""] * len(cols)
            row[0] = f"{r.t_ns / 1e9:.6f}"
            if isinstance(r, RangeFrame):
                for a, v in r.ranges_m.items():
                    if f"range_{a}" in pos:
                        row[pos[f"range_{a}"]] = f"{v:.4f}"
                for a, v in r.rssi_dbm.items():
                    if f"rssi_{a}" in pos:
                        row[pos[f"rssi_{a}"]] = f"{v:.1f}"
            elif isinstance(r, BaroSample):
                row[pos[f"p_{r.location}_pa"]] = f"{r.pressure_pa:.2f}"
                if r.temp_c is not None:
                    row[pos[f"temp_{r.location}_c"]] = f"{r.temp_c:.2f}"
            elif isinstance(r, ImuSample):
                for c, v in zip(ACC, r.acc_mps2):
                    row[pos[c]] = f"{v:.5f}"
                if r.gyro_radps is not None:
                    for c, v in zip(GYRO, r.gyro_radps):
                        row[pos[c]] = f"{v:.6f}"
                if r.quat_wxyz is not None:
                    for c, v in zip(QUAT, r.quat_wxyz):
                        row[pos[c]] = f"{v:.6f}"
            elif isinstance(r, TruthSample):
                for c, v in zip(TRUTH, r.p_m):
                    row[pos[c]] = f"{v:.4f}"
            else:
                continue
            w.writerow(row)
