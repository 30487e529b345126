"""Shared fixtures: a tiny model of each kind trained for 2 epochs on synthetic runs (seconds, not minutes)."""
from __future__ import annotations

import importlib.util

import pytest

from tests.learned import synthetic

HAS_TORCH = importlib.util.find_spec("torch") is not None
needs_torch = pytest.mark.skipif(not HAS_TORCH, reason="PyTorch (training extra) not installed")


def synthetic_dataset(train_seeds=(1, 2), val_seeds=(3,), duration_s=20.0):
    from hrc_localizer.learned import training as tr
    plan = tr.DataPlan(scenarios=("synthetic",), train_seeds=train_seeds, val_seeds=val_seeds)
    return tr.build_dataset(synthetic.paper_cell(), plan,
                            simulate=lambda spec, scenario, seed: (synthetic.records(seed, duration_s), None))


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory):
    """{kind: Trained} for 'lstm' and 'geo-lstm', trained for 3 epochs on three 30 s synthetic runs."""
    if not HAS_TORCH:
        pytest.skip("PyTorch (training extra) not installed")
    from hrc_localizer.learned import training as tr
    d = tmp_path_factory.mktemp("models")
    data = synthetic_dataset(train_seeds=(1, 2, 4), duration_s=30.0)
    return {kind: tr.train_model(synthetic.paper_cell(), data, kind, d / f"{kind}-tiny.onnx", epochs=3, seed=3)
            for kind in ("lstm", "geo-lstm")}
