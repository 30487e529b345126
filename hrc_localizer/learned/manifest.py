"""Model manifests (`models/<name>.json` beside `models/<name>.onnx`) and model lookup (torch-free).

A manifest records everything needed to use a model safely: the sha256 of the .onnx file, input and output
names and shapes, the normalisation constants, the cell it was trained for (anchor ids and positions and
the barometer setup, not the range offsets: ranges are offset-corrected before the model), the training
data (scenarios, seeds, logs), the epochs, validation metrics and the validation residual covariance.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrc_localizer.cell import ANCHOR_MATCH_TOLERANCE_M, Cell
from hrc_localizer.errors import InputError
from hrc_localizer.learned.features import Normalization

MANIFEST_VERSION = 1
KINDS = ("lstm", "geo-lstm")
MODELS_ENV = "HRC_LOCALIZER_MODELS"  # overrides the shipped models directory


def models_dir() -> Path:
    """Directory of the shipped models: $HRC_LOCALIZER_MODELS, else the package's `hrc_localizer/models/`
    (package data: installed with the package, editable or not)."""
    env = os.environ.get(MODELS_ENV)
    return Path(env) if env else Path(__file__).resolve().parents[1] / "models"


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()


def cell_signature(cell: Cell) -> dict[str, Any]:
    """What a model depends on in a cell: anchor ids and positions (m) in model input order, and the
    barometer setup (base barometer height, or single-barometer mode)."""
    b = cell.barometer
    return {"name": cell.name,
            "anchors": {a.id: list(a.position_m) for a in cell.anchors},
            "barometer": {"base_height_m": b.base_height_m, "start_height_m": b.start_height_m}}


def cell_mismatch(signature: dict[str, Any], cell: Cell, tol_m: float = ANCHOR_MATCH_TOLERANCE_M) -> str | None:
    """Why `cell` does not match a manifest's cell signature, or None when it matches."""
    trained = signature["anchors"]
    if set(trained) != set(cell.anchor_ids):
        return (f"anchors {sorted(cell.anchor_ids)} differ from the trained anchors {sorted(trained)}")
    for a in cell.anchors:
        d = math.dist(a.position_m, trained[a.id])
        if d > tol_m:
            return f"anchor {a.id} is {d:.3f} m from its trained position (tolerance {tol_m} m)"
    tb, b = signature["barometer"], cell.barometer
    if (tb["base_height_m"] is None) != (b.base_height_m is None):
        mode = lambda h: "a base barometer" if h is not None else "no base barometer"  # noqa: E731
        return f"the cell has {mode(b.base_height_m)}, the model was trained with {mode(tb['base_height_m'])}"
    if b.base_height_m is not None and abs(b.base_height_m - tb["base_height_m"]) > tol_m:
        return f"base barometer at {b.base_height_m} m, trained at {tb['base_height_m']} m"
    return None


@dataclass
class Manifest:
    """The JSON manifest of one model. `inputs` / `outputs`: name -> shape (a string for the dynamic batch
    axis). `residual_cov_m2`: 3x3 second moment of the validation errors (m^2, bias included)."""

    kind: str
    onnx_file: str
    sha256: str
    inputs: dict[str, list]
    outputs: dict[str, list]
    window_t: int
    anchor_ids: list[str]
    normalization: Normalization
    cell: dict[str, Any]
    residual_cov_m2: list[list[float]]
    training: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    version: int = MANIFEST_VERSION
    # where the training windows put the tag ({"voxel_m", "origin_m", "counts": {"i,j,k": n}}) and the
    # training range of every normalised range input: what the recommended estimator's guard compares
    # live inputs with (None in manifests written before they were recorded)
    training_support: dict[str, Any] | None = None
    input_ranges: dict[str, list[float]] | None = None

    def to_json(self) -> str:
        d = dict(self.__dict__)
        d["normalization"] = self.normalization.to_dict()
        return json.dumps(d, indent=2, sort_keys=False) + "\n"

    @classmethod
    def from_json(cls, text: str, source: str = "<manifest>") -> "Manifest":
        try:
            d = json.loads(text)
            d["normalization"] = Normalization.from_dict(d["normalization"])
            m = cls(**d)
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"not a valid model manifest ({type(exc).__name__}: {exc})", file=source) from None
        if m.kind not in KINDS:
            raise InputError(f"unknown model kind '{m.kind}' (expected one of {', '.join(KINDS)})", file=source)
        return m


def manifest_path(onnx_path: str | Path) -> Path:
    return Path(onnx_path).with_suffix(".json")


def read_manifest(onnx_path: str | Path) -> Manifest:
    mp = manifest_path(onnx_path)
    try:
        text = mp.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"model has no manifest (expected {mp.name} beside it)", file=onnx_path) from None
    return Manifest.from_json(text, str(mp))


def verified_manifest(onnx_path: str | Path, cell: Cell, kind: str | None = None) -> Manifest:
    """The manifest of `onnx_path` after checking the file's sha256, the model kind and the cell;
    `InputError` with the reason otherwise."""
    onnx_path = Path(onnx_path)
    if not onnx_path.is_file():
        raise InputError("no such model file", file=onnx_path)
    m = read_manifest(onnx_path)
    digest = sha256_file(onnx_path)
    if digest != m.sha256:
        raise InputError(f"sha256 {digest[:12]}... does not match the manifest ({m.sha256[:12]}...): "
                         "the model file was changed or replaced", file=onnx_path)
    if kind is not None and m.kind != kind:
        raise InputError(f"is a {m.kind} model, not {kind}", file=onnx_path)
    why = cell_mismatch(m.cell, cell)
    if why:
        raise InputError(f"trained for cell '{m.cell.get('name')}', not for '{cell.name}': {why}", file=onnx_path)
    return m


@dataclass(frozen=True)
class ModelChoice:
    """The model `find_model` picked (None: none) and, in words, why."""

    path: Path | None
    why: str


def shipped_model_with_sha256(sha256: str, directory: str | Path | None = None) -> Path | None:
    """The model in `directory` (default: `models_dir()`) whose manifest records `sha256` and whose file has
    it, or None: how a recording made in another checkout (its spec names the model by an absolute path
    there) finds the very same model here."""
    d = Path(directory) if directory is not None else models_dir()
    for onnx in sorted(d.glob("*.onnx")) if d.is_dir() else ():
        try:
            if read_manifest(onnx).sha256 == sha256 and sha256_file(onnx) == sha256:
                return onnx
        except InputError:
            continue
    return None


def _anchor_distance_m(m: Manifest, cell: Cell) -> float:
    """Largest distance (m) of a cell anchor from its trained position."""
    return max(math.dist(a.position_m, m.cell["anchors"][a.id]) for a in cell.anchors)


def find_model(cell: Cell, kind: str, directory: str | Path | None = None) -> ModelChoice:
    """The `kind` model in `directory` (default: `models_dir()`) whose manifest matches `cell` (anchor ids
    and positions within the tolerance, barometer setup) and says why. Among several matches the one whose
    anchors are closest to the cell's wins, then the one trained on recordings (real data of a cell beats
    simulation alone), then the newest manifest version, then the file name (so the choice is
    deterministic). Unreadable manifests are skipped here (loading the model reports them) and counted in
    the reason."""
    d = Path(directory) if directory is not None else models_dir()
    if not d.is_dir():
        return ModelChoice(None, f"no models directory {d}")
    matches, skipped, other = [], 0, 0
    for onnx in sorted(d.glob("*.onnx")):
        try:
            m = read_manifest(onnx)
        except InputError:
            skipped += 1
            continue
        if m.kind != kind:
            continue
        if cell_mismatch(m.cell, cell) is not None:
            other += 1
            continue
        matches.append((_anchor_distance_m(m, cell), -len(m.training.get("logs", [])), -m.version, onnx.name, onnx, m))
    notes = [f"{skipped} unreadable manifest(s) skipped"] if skipped else []
    if not matches:
        why = f"no {kind} model in {d} was trained for this cell ({other} for other cells)"
        return ModelChoice(None, "; ".join([why] + notes))
    matches.sort(key=lambda r: r[:4])
    dist, neg_logs, _, _, onnx, m = matches[0]
    why = (f"the only {kind} model in {d} trained for cell '{m.cell.get('name')}'" if len(matches) == 1 else
           f"of {len(matches)} {kind} models matching this cell, the one with the anchors closest to it "
           f"({dist * 1000:.0f} mm)" + (f" and trained on {-neg_logs} recording(s)" if neg_logs else ""))
    why += f" (anchors within {dist * 1000:.0f} mm of its training cell)" if len(matches) == 1 else ""
    return ModelChoice(onnx, "; ".join([why] + notes))
