"""The models shipped in hrc_localizer/models/ for the paper cell: verified manifests, lookup, a live output on a
simulated run the models were not trained on (seed 100, the benchmark's first seed)."""
from __future__ import annotations

import numpy as np
import pytest

from hrc_localizer.cell import load_cell
from hrc_localizer.estimate import Status
from hrc_localizer.learned import find_model
from hrc_localizer.learned.dataset import TEST_SEED_MIN
from hrc_localizer.learned.manifest import models_dir, verified_manifest
from hrc_localizer.scenario_bridge import paper_cell_spec

KINDS = ("lstm", "geo-lstm")


@pytest.fixture(scope="module")
def paper_cell():
    import scenarios
    return load_cell(scenarios.default_cell_path())


@pytest.mark.parametrize("kind", KINDS)
def test_shipped_model_verifies_and_is_found_for_the_paper_cell(kind, paper_cell):
    path = models_dir() / f"{kind}-paper-lab.onnx"
    assert path.is_file(), f"{path} is not shipped"
    m = verified_manifest(path, paper_cell, kind)
    assert find_model(paper_cell, kind).path == path
    assert m.window_t == 10 and m.anchor_ids == ["A", "B", "C", "D"]
    t = m.training
    assert t["epochs"] >= 1 and t["batch"] == 30 and t["hidden"] == 32
    assert max(t["train_seeds"] + t["val_seeds"]) < TEST_SEED_MIN
    assert not set(t["train_seeds"]) & set(t["val_seeds"])
    assert np.all(np.linalg.eigvalsh(np.array(m.residual_cov_m2)) > 0)


@pytest.mark.parametrize("kind", KINDS)
def test_shipped_model_tracks_a_held_out_run(kind, paper_cell):
    """Not a tuning target, a liveness check: on 15 s of task2 seed 100 the output moves with the hand,
    stays in the room and its error is far below that of a dead (constant) output."""
    import scenarios
    from firmware_io.records import TruthSample
    from hrc_localizer.evaluate import Track, metrics
    from hrc_localizer.methods import make_estimator
    from hrc_localizer.pipeline import localize
    run = scenarios.simulate("task2", TEST_SEED_MIN, paper_cell_spec(), duration_s=15)
    cell = paper_cell.with_offsets({a: (o, run.calibration_sd_m, run.range_sd_m)
                                    for a, o in run.calibrated_offsets_m.items()})
    est = localize([r for r in run.records if not isinstance(r, TruthSample)], cell, make_estimator(kind, cell))
    assert sum(e.status == Status.OK for e in est) > 0.9 * len(est)
    p = np.array([e.p_m for e in est])
    assert np.all(p >= np.array([-3.6, -2.6, -0.1])) and np.all(p <= np.array([3.6, 2.6, 2.7]))
    assert metrics(Track.from_estimates(est), *run.truth)["rmse_3d_m"] < 0.3


def test_models_are_package_data_of_hrc_localizer(monkeypatch):
    """The shipped models live inside the package and are declared as its package data, so a non-editable
    `pip install .` installs them next to the code (checked by hand: a wheel built from this tree holds
    hrc_localizer/models/*.onnx and *.json, and find_model in a fresh venv finds them)."""
    import tomllib
    from pathlib import Path

    import hrc_localizer
    from hrc_localizer.learned import manifest
    monkeypatch.delenv(manifest.MODELS_ENV, raising=False)
    package = Path(hrc_localizer.__file__).resolve().parent
    assert models_dir() == package / "models"
    root = package.parent
    data = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["hrc_localizer"]
    assert "models/*" in data


def test_a_recorded_model_path_that_is_gone_is_found_by_its_sha256(paper_cell, tmp_path):
    # a recording names its model by an absolute path in the checkout that made it (a committed golden
    # recording, a run from another machine): here that path holds nothing, the shipped model has its sha256
    import dataclasses
    from hrc_localizer import methods
    from hrc_localizer.errors import InputError
    from hrc_localizer.learned.manifest import shipped_model_with_sha256
    spec = methods.resolve(None, paper_cell)
    gone = dataclasses.replace(spec, model_path=str(tmp_path / "elsewhere" / "geo-lstm-paper-lab.onnx"))
    assert shipped_model_with_sha256(spec.model_sha256) == models_dir() / "geo-lstm-paper-lab.onnx"
    assert methods.build(gone, paper_cell).learned.sha256 == spec.model_sha256
    unknown = dataclasses.replace(gone, model_sha256="0" * 64)
    assert shipped_model_with_sha256(unknown.model_sha256) is None
    with pytest.raises(InputError, match="recorded model file is missing and no model .* has its sha256 0000"):
        methods.build(unknown, paper_cell)
