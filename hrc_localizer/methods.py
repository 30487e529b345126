"""Every `--method` in one place: the classical estimators (`hrc_localizer.estimators`), the learned ones
(`hrc_localizer.learned`, ONNX Runtime) and `recommended`, the default.

An estimator is made in two steps so that a run can say what it will use before anything heavy loads:
`resolve(method, cell, model)` picks the estimator and its model file (cheap: it reads and hashes the model's
manifest and file, but does not start ONNX Runtime) into a frozen `EstimatorSpec`; `build(spec, cell)` makes
the estimator and checks that it is the one the spec names. The runtime records the spec in a recording and
replay rebuilds the same estimator from it.

`recommended` is the robust EKF supervised by the robust snapshot fix, and, when a Geo-LSTM trained for this
cell is available (shipped in hrc_localizer/models/ or given with --model), that network fused under its
guard (`estimators.fused`, which also says which model was picked and why).

Every estimator's covariance is calibrated before the safety monitor sizes Z_d from it: `uncertainty(spec)`
is the estimator's `UncertaintyCalibration` from the shipped calibration file (`hrc_localizer/uncertainty`),
another file, or none (`UNCALIBRATED_CHOICE`: the estimator's own covariance, for fitting a calibration).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.estimators import ESTIMATORS, Estimator

RECOMMENDED = "recommended"
LEARNED = ("lstm", "geo-lstm")
# Methods whose geometry (SGL's circle intersections, and the learned models built on it or trained for spread
# layouts) has no answer for anchors on one line; the others fold their fixes into the room (anchor_line.py).
NEED_SPREAD_ANCHORS = ("sgl", *LEARNED)
# ONNX Runtime does not promise bit-exact results across builds (docs/facts.md, ONNX Runtime): replay compares every number
# downstream of a learned model within this tolerance (m, and relative); classical estimators exactly.
LEARNED_TOLERANCE_M = 1e-5

METHODS: dict[str, str] = {
    RECOMMENDED: "(default) the robust EKF supervised by the snapshot fix, fusing a Geo-LSTM trained for this "
                 "cell under a guard when one is available",
    **{name: description for name, (_factory, description) in ESTIMATORS.items()},
    "lstm": "range-only LSTM via ONNX Runtime (--model or the shipped model for this cell)",
    "geo-lstm": "Geo-LSTM (ranges + SGL prior) via ONNX Runtime (--model or the shipped model for this cell)",
}


@dataclass(frozen=True)
class EstimatorSpec:
    """The estimator of a run, resolved.

    requested: the method asked for (`recommended` when none was). method: the estimator's own name (what
    every estimate carries, e.g. `robust-ekf+geo-lstm`). description: one line saying what was chosen and
    why. model_path / model_sha256: the learned model file it loads and its sha256, None when it uses none.
    """

    requested: str
    method: str
    description: str
    model_path: str | None = None
    model_sha256: str | None = None

    @property
    def model_kind(self) -> str | None:
        """The learned model's kind (`lstm`, `geo-lstm`), None without one."""
        if self.model_path is None:
            return None
        return "geo-lstm" if self.requested == RECOMMENDED else self.requested

    @property
    def deterministic(self) -> bool:
        """True when replay must reproduce the estimates bit for bit (no learned model inside)."""
        return self.model_path is None

    @property
    def tolerance_m(self) -> float:
        """What replay allows between recorded and replayed numbers downstream of the estimator."""
        return 0.0 if self.deterministic else LEARNED_TOLERANCE_M


def _verified_model(cell: Cell, kind: str, model: str | Path | None) -> tuple[str, str]:
    """(absolute path, sha256) of `model` or of the shipped `kind` model for `cell`, verified."""
    from hrc_localizer.learned.manifest import verified_manifest
    from hrc_localizer.learned.runtime import resolve_model
    path = Path(resolve_model(cell, kind, model)).resolve()
    return str(path), verified_manifest(path, cell, kind).sha256


def resolve(method: str | None, cell: Cell, model: str | Path | None = None) -> EstimatorSpec:
    """The `EstimatorSpec` of `--method` (None: recommended) and `--model` for `cell`; `InputError` when the
    method is unknown, a model is given to a method that uses none, or no model fits the cell."""
    name = method or RECOMMENDED
    if name not in METHODS:
        raise InputError(f"unknown method '{name}' (choose from {', '.join(METHODS)})")
    if name in NEED_SPREAD_ANCHORS and cell.room_side is not None:
        usable = ", ".join(m for m in METHODS if m not in NEED_SPREAD_ANCHORS)
        raise InputError(f"'{name}' needs anchors spread in the horizontal plane; this cell's stand on one line "
                         f"(use {usable})", file=cell.source or None)
    if name == RECOMMENDED:
        found, why = _recommended_model(cell, model)
        if found is None:
            return EstimatorSpec(name, _recommended_method(False), _recommended_description(cell, None, why))
        path, sha = _verified_model(cell, "geo-lstm", found)
        return EstimatorSpec(name, _recommended_method(True), _recommended_description(cell, path, why, sha), path, sha)
    if name in LEARNED:
        path, sha = _verified_model(cell, name, model)
        return EstimatorSpec(name, name, f"{name} (model {path}, sha256 {sha[:12]})", path, sha)
    if model is not None:
        raise InputError(f"--model is for learned methods ({', '.join(LEARNED)}, {RECOMMENDED}), not '{name}'")
    return EstimatorSpec(name, name, name)


# --- the recommended estimator: which model and why (resolve, before anything loads), its name and
# description, and the estimator (build) ------------------------------------------------------------------

SUPERVISED = "robust-ekf+snapshot"


def _recommended_model(cell: Cell, model_path: str | Path | None = None) -> tuple[Path | None, str]:
    """(the Geo-LSTM model the recommended estimator uses for `cell`, why): `model_path` when given, else the
    shipped model `find_model` picks (None when none fits, and why)."""
    if model_path is not None:
        return Path(model_path), "given with --model"
    try:
        from hrc_localizer.learned import find_model
    except ImportError:
        return None, "learned models not installed"
    choice = find_model(cell, "geo-lstm")
    return choice.path, choice.why


def _recommended_method(with_model: bool) -> str:
    """The method name every estimate of the recommended estimator carries."""
    return f"{SUPERVISED}+geo-lstm" if with_model else SUPERVISED


def _recommended_description(cell: Cell, model_path: str | Path | None, why: str, sha256: str | None = None) -> str:
    """One line saying what the recommended estimator is for `cell` and why."""
    from hrc_localizer.estimators.robust_ekf import RobustEkf
    filter_notes = f"z from {RobustEkf(cell).vertical_source}"
    if cell.covariance is not None:
        filter_notes += f"; covariance x{cell.covariance.factor:.4g} as calibrated on this cell"
    if model_path is None:
        return f"robust-ekf supervised by the snapshot fix ({filter_notes}; {why})"
    sha = f", sha256 {sha256[:12]}" if sha256 else ""
    return (f"{_recommended_method(True)}: robust-ekf supervised by the snapshot fix ({filter_notes}), "
            f"Geo-LSTM model {model_path}{sha} fused under its guard: {why}")


def _build_recommended(cell: Cell, model_path: str | Path | None = None):
    """The recommended estimator: the supervised robust EKF, with the Geo-LSTM `model_path` fused under its
    guard when one is given."""
    from hrc_localizer.estimators.fused import EkfWithLearned, SnapshotSupervisor
    from hrc_localizer.estimators.robust_ekf import RobustEkf
    ekf = SnapshotSupervisor(RobustEkf(cell))
    if model_path is None:
        return ekf
    return EkfWithLearned(ekf, _learned("geo-lstm", cell, model_path))


def _learned(kind: str, cell: Cell, path: str):
    from hrc_localizer.learned import make_learned
    return make_learned(kind, cell, path)


def _model_file(spec: EstimatorSpec) -> str | None:
    """The model file to load for `spec`: its recorded path, or, when no file is there (a recording made in
    another checkout or on another machine), the shipped model with the recorded sha256."""
    if spec.model_path is None or Path(spec.model_path).is_file():
        return spec.model_path
    from hrc_localizer.learned.manifest import models_dir, shipped_model_with_sha256
    found = shipped_model_with_sha256(spec.model_sha256)
    if found is None:
        raise InputError(f"the recorded model file is missing and no model in {models_dir()} has its sha256 "
                         f"{spec.model_sha256}", file=spec.model_path)
    return str(found)


def build(spec: EstimatorSpec, cell: Cell) -> Estimator:
    """The estimator `spec` names; `InputError` when what loads is not what the spec recorded (another model
    file, another estimator). A recorded model path that holds no file is looked up by its sha256 among the
    shipped models (`_model_file`)."""
    model_path = _model_file(spec)
    if spec.requested == RECOMMENDED:
        est = _build_recommended(cell, model_path)
        sha = est.learned.sha256 if model_path is not None else None
    elif spec.requested in LEARNED:
        est = _learned(spec.requested, cell, model_path)
        sha = est.sha256
    else:
        est, sha = ESTIMATORS[spec.requested][0](cell), None
    if est.method != spec.method or sha != spec.model_sha256:
        raise InputError(f"the estimator built ({est.method}, model sha256 {sha}) is not the one recorded "
                         f"({spec.method}, model sha256 {spec.model_sha256})")
    return est


UNCALIBRATED_CHOICE = "none"  # `uncertainty(spec, "none")`: the estimator's covariance as it is


def uncertainty(spec: EstimatorSpec, calibration: str | Path | None = None, z_d_along: str = "largest_axis"):
    """The `UncertaintyCalibration` of the estimator `spec` names, for Z_d sized in the sense `z_d_along`
    (`MonitorParams.z_d_along`): from the shipped calibration file (`calibration` None), the file
    `calibration`, or the identity model (`UNCALIBRATED_CHOICE`). A method the file does not calibrate gets
    the identity model, recorded as uncalibrated (say so in its description: its Z_d rests on its own
    covariance). `InputError` for a malformed file, or one that calibrates the method only in the other
    sense (`CalibrationFile.for_method`)."""
    from hrc_localizer.uncertainty import UncertaintyCalibration, load_calibration
    if calibration == UNCALIBRATED_CHOICE:
        return UncertaintyCalibration(spec.method)
    file = load_calibration() if calibration is None else load_calibration(calibration)
    return file.for_method(spec.method, z_d_along)


def make_estimator(method: str | None, cell: Cell, model: str | Path | None = None) -> Estimator:
    """The estimator of `--method` (None: recommended) for `cell`."""
    return build(resolve(method, cell, model), cell)


def recommended_estimator(cell: Cell, model: str | Path | None = None) -> tuple[Estimator, str]:
    """(the recommended estimator for `cell`, one line saying what it chose)."""
    spec = resolve(RECOMMENDED, cell, model)
    return build(spec, cell), spec.description
