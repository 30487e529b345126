"""ONNX Runtime serving: torch-free import, manifest verification, model lookup, streaming estimator."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from hrc_localizer.errors import InputError
from hrc_localizer.estimate import Status
from hrc_localizer.pipeline import localize
from tests.learned import synthetic

CELL = synthetic.paper_cell()


def test_runtime_and_registry_never_import_torch():
    code = ("import sys\n"
            "import hrc_localizer.learned as L, hrc_localizer.learned.runtime, hrc_localizer.learned.manifest\n"
            "import hrc_localizer.learned.dataset\n"
            "import hrc_localizer.methods as M; assert {'lstm', 'geo-lstm'} <= set(M.METHODS)\n"
            "print('torch' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _copy(trained, tmp_path):
    dst = tmp_path / trained.onnx_path.name
    shutil.copy(trained.onnx_path, dst)
    shutil.copy(trained.onnx_path.with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def test_loading_refuses_a_changed_model_file(tiny_models, tmp_path):
    from hrc_localizer.learned.runtime import OnnxModel
    path = _copy(tiny_models["geo-lstm"], tmp_path)
    OnnxModel.load(path, CELL, "geo-lstm")
    with open(path, "ab") as f:
        f.write(b"\0")
    with pytest.raises(InputError, match="sha256 .* does not match the manifest"):
        OnnxModel.load(path, CELL, "geo-lstm")


def test_loading_refuses_a_model_of_another_cell_or_kind(tiny_models):
    from hrc_localizer.learned.runtime import OnnxModel
    path = tiny_models["geo-lstm"].onnx_path
    moved = CELL.with_offsets({})
    a = moved.anchors[1]
    moved = replace(moved, anchors=(moved.anchors[0], replace(a, position_m=(a.position_m[0] + 0.2, *a.position_m[1:])),
                                    *moved.anchors[2:]))
    with pytest.raises(InputError, match="anchor B is 0.200 m from its trained position"):
        OnnxModel.load(path, moved, "geo-lstm")
    renamed = replace(CELL, anchors=(replace(CELL.anchors[0], id="A2"), *CELL.anchors[1:]))
    with pytest.raises(InputError, match="differ from the trained anchors"):
        OnnxModel.load(path, renamed, "geo-lstm")
    single = replace(CELL, barometer=replace(CELL.barometer, base_height_m=None, start_height_m=1.0))
    with pytest.raises(InputError, match="no base barometer"):
        OnnxModel.load(path, single, "geo-lstm")
    with pytest.raises(InputError, match="is a geo-lstm model, not lstm"):
        OnnxModel.load(path, CELL, "lstm")


def test_range_offsets_do_not_prevent_a_match(tiny_models):
    from hrc_localizer.learned.runtime import OnnxModel
    calibrated = CELL.with_offsets({"A": (0.25, 0.02, 0.08)})
    OnnxModel.load(tiny_models["lstm"].onnx_path, calibrated, "lstm")


def test_find_model_picks_the_matching_kind_and_cell(tiny_models, tmp_path):
    from hrc_localizer.learned import find_model
    for t in tiny_models.values():
        _copy(t, tmp_path)
    (tmp_path / "broken.onnx").write_bytes(b"x")
    (tmp_path / "broken.json").write_text("{not json")
    geo = find_model(CELL, "geo-lstm", tmp_path)
    assert geo.path.name == "geo-lstm-tiny.onnx"
    assert "the only geo-lstm model" in geo.why and "1 unreadable manifest(s) skipped" in geo.why
    assert find_model(CELL, "lstm", tmp_path).path.name == "lstm-tiny.onnx"
    other = replace(CELL, anchors=CELL.anchors[:3])
    none = find_model(other, "geo-lstm", tmp_path)
    assert none.path is None and "no geo-lstm model" in none.why and "1 for other cells" in none.why


def test_find_model_prefers_the_closest_anchors_then_recordings_and_says_why(tiny_models, tmp_path):
    """Several models match a cell: the choice is not the first file by name but the best match, and the
    reason says which rule decided."""
    import json
    from hrc_localizer.learned import find_model
    t = tiny_models["geo-lstm"]
    for name, shift_m, logs in (("a-far", 0.04, []), ("b-near", 0.0, []), ("c-near-real", 0.0, [{"path": "x.csv"}])):
        onnx = tmp_path / f"{name}.onnx"
        onnx.write_bytes(t.onnx_path.read_bytes())
        d = json.loads(t.onnx_path.with_suffix(".json").read_text())
        d["onnx_file"] = onnx.name
        d["cell"]["anchors"]["A"][0] += shift_m
        d["training"]["logs"] = logs
        onnx.with_suffix(".json").write_text(json.dumps(d))
    choice = find_model(CELL, "geo-lstm", tmp_path)
    assert choice.path.name == "c-near-real.onnx"
    assert "of 3 geo-lstm models matching this cell" in choice.why and "trained on 1 recording(s)" in choice.why


def test_estimator_without_any_model_says_how_to_get_one(tmp_path, monkeypatch):
    from hrc_localizer.learned import manifest
    from hrc_localizer.methods import make_estimator
    monkeypatch.setenv(manifest.MODELS_ENV, str(tmp_path))
    with pytest.raises(InputError, match="no shipped geo-lstm model matches cell 'paper-lab'.*hrc-localizer train"):
        make_estimator("geo-lstm", CELL)


@pytest.mark.parametrize("kind", ["lstm", "geo-lstm"])
def test_streaming_estimator_warms_up_then_reports_ok(tiny_models, kind):
    from hrc_localizer.methods import make_estimator
    est = make_estimator(kind, CELL, model=str(tiny_models[kind].onnx_path))
    out = localize(synthetic.records(50, 3.0, dropout=0.0, nlos=0.0), CELL, est)
    assert [e.status for e in out[:9]] == [Status.DEGRADED] * 9
    assert out[0].reason == "warming up (1/10 ticks)"
    assert all(e.status == Status.OK and e.reason == "" for e in out[10:])
    assert all(e.method == kind for e in out)
    base = np.array(tiny_models[kind].manifest.residual_cov_m2)
    np.testing.assert_allclose(out[20].cov_m2, base)
    np.testing.assert_allclose(out[0].cov_m2, base * 10)


def test_streaming_output_equals_batch_inference_on_the_same_windows(tiny_models):
    """The estimator's per-tick output is the network applied to the window of the last 10 ticks."""
    from hrc_localizer.learned.dataset import make_windows, run_features
    from hrc_localizer.learned.runtime import GeoLstmEstimator, OnnxModel
    t = tiny_models["geo-lstm"]
    recs = synthetic.records(51, 4.0)
    out = localize(recs, CELL, GeoLstmEstimator(CELL, t.onnx_path))
    norm = t.manifest.normalization
    w = make_windows([run_features("x", recs, CELL, CELL.anchor_ids, norm)], norm)
    y = norm.unit_to_pos(OnnxModel.load(t.onnx_path, CELL).predict_unit(w.ranges, w.prior))
    np.testing.assert_allclose(np.array([e.p_m for e in out[9:]]), y, atol=1e-5)


def test_anchor_silence_degrades_then_loses_the_fix(tiny_models):
    from hrc_localizer.learned.runtime import GeoLstmEstimator
    from firmware_io.records import RangeFrame
    recs = synthetic.records(52, 4.0, dropout=0.0, nlos=0.0)
    t_cut = 2_000_000_000
    # anchor C falls silent at 2 s: after the front end's 0.5 s age limit its range is filled
    recs = [r if not (isinstance(r, RangeFrame) and r.t_ns >= t_cut)
            else RangeFrame(r.t_ns, {k: v for k, v in r.ranges_m.items() if k != "C"}) for r in recs]
    out = localize(recs, CELL, GeoLstmEstimator(CELL, tiny_models["geo-lstm"].onnx_path))
    late = [e for e in out if e.t_ns >= t_cut + 600_000_000]
    assert late and all(e.status == Status.DEGRADED and "from C (filled from the SGL prior)" in e.reason for e in late)
    assert all(np.trace(e.cov_m2) > 4 * np.trace(out[20].cov_m2) for e in late)
    stale = [e for e in out if t_cut + 200_000_000 <= e.t_ns <= t_cut + 450_000_000]
    assert stale and all("held ranges from C" in e.reason for e in stale)
    # no range at all: lost, at the last position
    silent = [r for r in recs if not isinstance(r, RangeFrame) or r.t_ns < t_cut]
    out = localize(silent, CELL, GeoLstmEstimator(CELL, tiny_models["geo-lstm"].onnx_path))
    assert out[-1].status == Status.LOST and np.all(np.isfinite(out[-1].p_m))


def test_manifest_json_round_trips(tiny_models):
    from hrc_localizer.learned.manifest import Manifest
    m = tiny_models["lstm"].manifest
    again = Manifest.from_json(m.to_json())
    assert again == m
    with pytest.raises(InputError, match="not a valid model manifest"):
        Manifest.from_json(json.dumps({"kind": "lstm"}))
