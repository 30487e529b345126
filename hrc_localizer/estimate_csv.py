"""The estimate CSV (docs/formats.md section 3): one row per localisation tick.

`t_s,x_m,y_m,z_m,cov_xx,cov_xy,cov_xz,cov_yy,cov_yz,cov_zz,status` plus two optional columns this
implementation adds: `method` and `reason` (why the status is not ok).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Iterable

import numpy as np

from hrc_localizer.errors import InputError
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.evaluate import Track
from hrc_localizer.sensor_log import seconds_to_ns

HEADER = ["t_s", "x_m", "y_m", "z_m", "cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz", "status"]
EXTRA = ["method", "reason"]
_COV = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


def write_estimates(path: str | Path, estimates: Iterable[Estimate]) -> int:
    n = 0
    with Path(path).open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(HEADER + EXTRA)
        for e in estimates:
            p = ["" if not math.isfinite(v) else f"{v:.4f}" for v in e.p_m]
            c = [f"{e.cov_m2[i, j]:.6g}" for i, j in _COV]
            w.writerow([f"{e.t_ns / 1e9:.6f}", *p, *c, str(e.status), e.method, e.reason])
            n += 1
    return n


def read_estimates(path: str | Path) -> Track:
    path = Path(path)
    try:
        f = path.open(newline="", encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("no such estimate file", file=path) from None
    except IsADirectoryError:
        raise InputError("is a directory, not an estimate CSV", file=path) from None
    with f:
        try:
            return _parse(path, f)
        except UnicodeDecodeError:
            raise InputError("not a UTF-8 text file: evaluate takes the estimate CSV written by `locate`",
                             file=path) from None


def _parse(path: Path, f) -> Track:
    t, p, cov, status = [], [], [], []
    reader = csv.reader(f)
    header = next(reader, None)
    if header is None or header[: len(HEADER)] != HEADER:
        raise InputError(f"not an estimate CSV: the header must start with {','.join(HEADER)}", file=path, line=1)
    words = {s.value for s in Status}
    for line_no, row in enumerate(reader, start=2):
        if not row:
            continue
        if len(row) < len(HEADER):
            raise InputError(f"row has {len(row)} fields, expected at least {len(HEADER)}", file=path, line=line_no)
        try:
            vals = [float(x) if x != "" else math.nan for x in row[1:10]]
            t.append(seconds_to_ns(float(row[0])))
        except ValueError as exc:
            raise InputError(f"bad number ({exc})", file=path, line=line_no) from None
        if row[10] not in words:
            raise InputError(f"unknown status {row[10]!r}", file=path, line=line_no, column="status")
        m = np.empty((3, 3))
        for (i, j), v in zip(_COV, vals[3:]):
            m[i, j] = m[j, i] = v
        p.append(vals[:3])
        cov.append(m)
        status.append(row[10])
    if not t:
        raise InputError("no estimate rows", file=path)
    return Track(np.array(t, dtype=np.int64), np.array(p), np.array(cov), np.array(status))
