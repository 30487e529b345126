"""PyTorch models: architecture, the live output (docs/errata.md item 6), determinism, and ONNX Runtime parity."""
from __future__ import annotations

import json

import numpy as np
import pytest

from tests.learned.conftest import needs_torch, synthetic_dataset

pytestmark = needs_torch


def test_geo_lstm_has_two_2_layer_hidden_32_branches_and_a_concat_fc():
    from hrc_localizer.learned import model_torch as mt
    m = mt.build("geo-lstm", 4, seed=0)
    assert (m.ranges.input_size, m.ranges.hidden_size, m.ranges.num_layers) == (4, 32, 2)
    assert (m.prior.input_size, m.prior.hidden_size, m.prior.num_layers) == (3, 32, 2)
    assert (m.fc.in_features, m.fc.out_features) == (64, 3)
    r = mt.build("lstm", 5, seed=0)
    assert (r.ranges.input_size, r.ranges.num_layers, r.fc.in_features) == (5, 2, 32)


@pytest.mark.parametrize("kind", ["lstm", "geo-lstm"])
def test_fresh_model_output_is_alive(kind):
    """Dead-output guard (docs/errata.md item 6): with the 0.5 output bias every output unit is positive on random
    inputs at initialisation, so the ReLU passes gradients from the first step."""
    import torch
    from hrc_localizer.learned import model_torch as mt
    for seed in range(5):
        m = mt.build(kind, 4, seed=seed).eval()
        torch.manual_seed(100 + seed)
        x = (torch.rand(64, 10, 4),) + ((torch.rand(64, 10, 3),) if kind == "geo-lstm" else ())
        with torch.inference_mode():
            y = m(*x)
        assert (y > 0).all(), f"seed {seed}: a ReLU output is dead at initialisation"
        np.testing.assert_allclose(m.fc.bias.detach().numpy(), 0.5)


def test_training_reduces_loss_and_output_stays_alive(tiny_models):
    """After training, the outputs are still positive and follow the tag (a dead ReLU output would be
    exactly 0 - the room's corner - for every window)."""
    from hrc_localizer.learned import model_torch as mt
    from hrc_localizer.learned.dataset import make_windows
    data = synthetic_dataset(train_seeds=(), val_seeds=(9,), duration_s=20.0)
    w = make_windows(data.val_runs, data.norm)
    for kind, t in tiny_models.items():
        assert t.train_loss[-1] < t.train_loss[0], kind
        from hrc_localizer.learned.runtime import OnnxModel
        from tests.learned.synthetic import paper_cell
        m = OnnxModel.load(t.onnx_path, paper_cell(), kind)
        y = m.predict_unit(w.ranges, w.prior)
        assert (y > 0).mean() > 0.99, kind
        assert np.corrcoef(y[:, 0], w.target[:, 0])[0, 1] > 0.5, kind  # x follows the truth
    assert mt.OUTPUT_BIAS_INIT == 0.5


def test_a_negative_output_bias_kills_the_relu_output():
    """The failure the guard above protects against (docs/errata.md item 6): with the output pre-activation below 0
    for every input, the ReLU outputs 0 and the FC receives no gradient at all."""
    import torch
    from hrc_localizer.learned import model_torch as mt
    m = mt.build("geo-lstm", 4, seed=0)
    with torch.no_grad():
        m.fc.bias.fill_(-5.0)
    x = (torch.rand(30, 10, 4), torch.rand(30, 10, 3))
    loss = ((m(*x) - 0.5) ** 2).mean()
    loss.backward()
    assert float(m(*x).detach().abs().max()) == 0.0
    assert float(m.fc.weight.grad.abs().max()) == 0.0


def test_training_is_deterministic_for_a_seed():
    from hrc_localizer.learned import model_torch as mt
    from hrc_localizer.learned.dataset import make_windows
    data = synthetic_dataset(train_seeds=(1,), val_seeds=(2,), duration_s=6.0)
    tw, vw = make_windows(data.train_runs, data.norm), make_windows(data.val_runs, data.norm)
    a = mt.train("geo-lstm", 4, tw, vw, mt.TrainParams(epochs=2, seed=11))
    b = mt.train("geo-lstm", 4, tw, vw, mt.TrainParams(epochs=2, seed=11))
    c = mt.train("geo-lstm", 4, tw, vw, mt.TrainParams(epochs=2, seed=12))
    assert a.train_loss == b.train_loss and a.val_loss == b.val_loss
    for k, v in a.model.state_dict().items():
        assert np.array_equal(v.numpy(), b.model.state_dict()[k].numpy()), k
    assert a.train_loss != c.train_loss


@pytest.mark.parametrize("kind", ["lstm", "geo-lstm"])
@pytest.mark.parametrize("batch", [1, 7])
def test_onnx_runtime_matches_pytorch_within_1e_5(kind, batch, tmp_path):
    import torch
    from hrc_localizer.learned import model_torch as mt
    from hrc_localizer.learned.runtime import make_session
    m = mt.build(kind, 4, seed=5)
    # a few steps away from the initial weights so the check is not on a near-constant output
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        x = (torch.rand(30, 10, 4, generator=g),) + ((torch.rand(30, 10, 3, generator=g),) if kind == "geo-lstm" else ())
        opt.zero_grad(); ((m(*x) - 0.3) ** 2).mean().backward(); opt.step()
    path = tmp_path / "m.onnx"
    mt.export_onnx(m, 4, 10, path)
    sess = make_session(path)
    rng = np.random.default_rng(batch)
    for _ in range(5):
        r = rng.random((batch, 10, 4), dtype=np.float32)
        p = rng.random((batch, 10, 3), dtype=np.float32)
        feeds = {"ranges": r, "prior": p} if kind == "geo-lstm" else {"ranges": r}
        y_ort = sess.run(None, feeds)[0]
        with torch.inference_mode():
            y_pt = m(*(torch.from_numpy(v) for v in feeds.values())).numpy()
        assert y_ort.shape == (batch, 3)
        np.testing.assert_allclose(y_ort, y_pt, atol=1e-5, rtol=0)


def test_manifest_records_training_and_normalisation(tiny_models):
    t = tiny_models["geo-lstm"]
    d = json.loads(t.onnx_path.with_suffix(".json").read_text())
    assert d["kind"] == "geo-lstm" and d["window_t"] == 10
    assert d["inputs"] == {"ranges": ["batch", 10, 4], "prior": ["batch", 10, 3]}
    assert d["outputs"] == {"position": ["batch", 3]}
    assert d["normalization"]["pos_min_m"] == [-3.5, -2.5, 0.0]
    assert d["cell"]["anchors"]["A"] == [-2.485, -2.485, 1.914]
    assert d["training"]["train_seeds"] == [1, 2, 4] and d["training"]["val_seeds"] == [3]
    cov = np.array(d["residual_cov_m2"])
    assert cov.shape == (3, 3) and np.all(np.linalg.eigvalsh(cov) > 0)
    assert tiny_models["lstm"].manifest.inputs == {"ranges": ["batch", 10, 4]}
    # what the recommended estimator's guard compares live inputs with
    support = d["training_support"]
    assert support["voxel_m"] > 0 and sum(support["counts"].values()) == d["metrics"]["train_windows"]
    lo, hi = np.array(d["input_ranges"]["ranges_unit_min"]), np.array(d["input_ranges"]["ranges_unit_max"])
    assert lo.shape == (4,) and np.all((0 < lo) & (lo < hi))
    assert t.plot_path is not None and t.plot_path.stat().st_size > 0
