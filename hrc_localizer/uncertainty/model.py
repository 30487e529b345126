"""The calibrated uncertainty model: how an estimator's own covariance becomes the one the safety monitor
sizes Z_d from.

    cov_calibrated = factor^2 cov + floor_m^2 I     (m^2)

with one (factor, floor) for a hand whose status is `ok` and one for `degraded` (the integrity monitor's
and the watchdog's doubt: on the calibration runs wls's errors while degraded needed twice the floor of
its ok ticks); a `lost` hand keeps its covariance (the monitor stops the robot whatever Z_d says). So the
monitor's Z_d = k(99.9 %) sqrt(lambda_max(cov_calibrated)) + v_h age bounds the true hand with the SSM
confidence. `factor` (>= 1 in every shipped fit) says by how much the estimator under-states its spread;
`floor_m` covers what no covariance of the estimator knows about (an NLOS bias it has not detected, a
network's error out of its training). Fitted per method (the estimator's name, e.g.
`robust-ekf+snapshot+geo-lstm`) on calibration seeds by `fit.fit_calibration` and shipped, with their
provenance, in `hrc_localizer/models/uncertainty.toml` (docs/localizer.md, docs/formats.md section 6).

A calibration holds for the sense the monitor sizes Z_d in (`MonitorParams.z_d_along`): `[method.NAME]`
tables for Z_d on the largest axis (the default), `[along_normal.NAME]` tables for Z_d along the
hand-robot normal (3.09 sqrt(n' P n)), which needs a fit of its own: a covariance's tail along one
direction is not its tail in 3-D.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrc_localizer.errors import InputError, read_text_file

SHIPPED_PATH = Path(__file__).resolve().parents[1] / "models" / "uncertainty.toml"
FORMAT_VERSION = 1
UNCALIBRATED = "uncalibrated"  # the `source` of the identity model: the estimator's covariance as it is
NUMBERS = ("factor", "floor_m", "degraded_factor", "degraded_floor_m")


@dataclass(frozen=True)
class UncertaintyCalibration:
    """One method's calibration (see module doc). factor, degraded_factor: dimensionless, >= 0.001;
    floor_m, degraded_floor_m: m, >= 0. method: the estimator name it was fitted for; source: where it
    came from (file and sha256 of the calibration file, or `UNCALIBRATED`)."""

    method: str = ""
    factor: float = 1.0
    floor_m: float = 0.0
    degraded_factor: float = 1.0
    degraded_floor_m: float = 0.0
    source: str = UNCALIBRATED

    def __post_init__(self) -> None:
        for name in NUMBERS:
            v, least = getattr(self, name), 1e-3 if name.endswith("factor") else 0.0
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= least):
                raise InputError(f"uncertainty calibration of '{self.method}': {name} must be finite and "
                                 f">= {least:g}, got {v!r}")

    @property
    def is_identity(self) -> bool:
        return self.factor == self.degraded_factor == 1.0 and self.floor_m == self.degraded_floor_m == 0.0

    def pair(self, status: str) -> tuple[float, float] | None:
        """(factor, floor_m) for a hand of `status`; None for `lost` (its covariance is kept)."""
        if status == "lost":
            return None
        return (self.degraded_factor, self.degraded_floor_m) if status == "degraded" else (self.factor, self.floor_m)

    def covariance(self, cov_m2: np.ndarray, status: str = "ok") -> np.ndarray:
        """The calibrated covariance (m^2) of `cov_m2` (3, 3) for a hand of `status`."""
        pair = self.pair(status)
        if pair is None or pair == (1.0, 0.0):
            return cov_m2
        factor, floor = pair
        return factor ** 2 * np.asarray(cov_m2, dtype=float) + floor ** 2 * np.eye(3)

    def apply(self, estimate, status: str):
        """`estimate` (an `Estimate`) with the covariance the monitor sizes Z_d from (`Estimate.bound_cov_m2`:
        its protection covariance when it has one) calibrated for a hand of `status` (the status the
        monitor will see: the estimator's made worse by the watchdog). The result carries no protection
        covariance: its `cov_m2` is the monitor's."""
        cov = self.covariance(estimate.bound_cov_m2, status)
        if cov is estimate.cov_m2:
            return estimate
        return dataclasses.replace(estimate, cov_m2=cov, protection_cov_m2=None)


IDENTITY = UncertaintyCalibration()


SECTIONS = {"largest_axis": "method", "normal": "along_normal"}  # z_d_along -> the file's tables


@dataclass(frozen=True)
class CalibrationFile:
    """A calibration file: the per-method models and, per method, the provenance the fit wrote beside
    them (seeds, scenarios, command, date, target, the coverage it measured), kept as it was read;
    `models`/`provenance` for Z_d on the largest axis, `along_normal`/`along_normal_provenance` for Z_d
    along the normal (empty when the file has no such tables). `source`: the file, for messages."""

    models: dict[str, UncertaintyCalibration]
    provenance: dict[str, dict]
    along_normal: dict[str, UncertaintyCalibration] = dataclasses.field(default_factory=dict)
    along_normal_provenance: dict[str, dict] = dataclasses.field(default_factory=dict)
    source: str = ""

    def for_method(self, method: str, z_d_along: str = "largest_axis") -> UncertaintyCalibration:
        """The calibration of estimator `method` for Z_d sized in the sense `z_d_along`; the identity model
        (uncalibrated) when the file calibrates the method in neither sense. `InputError` when it calibrates
        it only on the largest axis and `z_d_along` is "normal": those numbers do not hold along a normal."""
        if z_d_along not in SECTIONS:
            raise ValueError(f"z_d_along must be one of {', '.join(SECTIONS)}, got {z_d_along!r}")
        if z_d_along == "normal":
            if method in self.along_normal:
                return self.along_normal[method]
            if method in self.models:
                raise InputError(f"no calibration along the normal for '{method}' (only for Z_d on the largest "
                                 "axis): run `hrc-localizer calibrate-uncertainty --z-d-along normal`",
                                 file=self.source or None, key=f"along_normal.{method}")
        return self.models.get(method, UncertaintyCalibration(method))


def parse_calibration(text: str, source: str) -> CalibrationFile:
    """A calibration file's text; `InputError` naming `source` and the key when it is malformed."""
    import hashlib
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", file=source) from None
    if doc.get("format_version") != FORMAT_VERSION:
        raise InputError(f"format_version {doc.get('format_version')!r}: expected {FORMAT_VERSION}", file=source,
                         key="format_version")
    methods = doc.get("method")
    if not isinstance(methods, dict) or not methods:
        raise InputError("no [method.NAME] tables", file=source, key="method")
    along_normal = doc.get("along_normal", {})
    if not isinstance(along_normal, dict):
        raise InputError("not a table of [along_normal.NAME] tables", file=source, key="along_normal")
    label = f"{Path(source).name} sha256 {hashlib.sha256(text.encode()).hexdigest()[:12]}"
    return CalibrationFile(*_tables(methods, "method", source, label),
                           *_tables(along_normal, "along_normal", source, label), source=source)


def _tables(tables: dict, section: str, source: str, label: str) -> tuple[dict, dict]:
    """({name: model}, {name: provenance}) of one section's `[SECTION.NAME]` tables."""
    models, provenance = {}, {}
    for name, table in tables.items():
        if not isinstance(table, dict):
            raise InputError("not a table", file=source, key=f"{section}.{name}")
        for key in NUMBERS:
            if key not in table:
                raise InputError("missing", file=source, key=f"{section}.{name}.{key}")
        try:
            models[name] = UncertaintyCalibration(name, **{k: table[k] for k in NUMBERS},
                                                  source=f"{label} {section}" if section != "method" else label)
        except InputError as exc:
            raise InputError(exc.problem, file=source, key=f"{section}.{name}") from None
        provenance[name] = {k: v for k, v in table.items() if k not in NUMBERS}
    return models, provenance


def load_calibration(path: str | Path = SHIPPED_PATH) -> CalibrationFile:
    """The calibration file at `path` (default: the shipped one)."""
    return parse_calibration(read_text_file(path, "uncertainty calibration file"), str(path))
