"""`bench_stages` returns per-call durations for every stage (no timing asserts: timing never decides a test)."""
from __future__ import annotations

import importlib.util

from hrc_localizer.learned import bench
from tests.learned.conftest import needs_torch


@needs_torch
def test_bench_stages_returns_n_durations_per_stage():
    out = bench.bench_stages(n=20)
    assert set(out) == {"lstm_onnx", "lstm_torch", "geo_lstm_onnx", "geo_lstm_torch"}
    for name, d in out.items():
        assert isinstance(d, list) and len(d) == 20, name
        assert all(isinstance(x, int) and x > 0 for x in d), name


def test_torch_stages_are_reported_skipped_without_torch(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "torch" else real(name, *a))
    out = bench.bench_stages(n=5)
    assert out["lstm_torch"] == out["geo_lstm_torch"] == "skipped: PyTorch not installed"
    # the ORT stages run the shipped models, which need no torch
    for name in ("lstm_onnx", "geo_lstm_onnx"):
        assert isinstance(out[name], (list, str))
        if isinstance(out[name], list):
            assert len(out[name]) == 5
