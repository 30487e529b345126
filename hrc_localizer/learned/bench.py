"""Per-tick timing of learned inference: ONNX Runtime vs PyTorch eager, one streaming window per call.

Each call is one tick's inference on a (1, T, N) window (plus the (1, T, 3) prior for the Geo-LSTM), one
thread each. ORT runs the shipped paper-cell models when present (else a model exported on the fly);
PyTorch runs a seeded model of the same architecture (timing does not depend on the weight values).
Benchmark code may read the clock (`time.perf_counter_ns`); nothing here decides a test.
"""
from __future__ import annotations

import importlib.util
import tempfile
import time
from pathlib import Path

import numpy as np

from hrc_localizer.learned.features import WINDOW_T

TORCH_SKIPPED = "skipped: PyTorch not installed"
N_ANCHORS = 4  # the paper cell
STAGES = {"lstm_onnx": ("lstm", "onnx"), "lstm_torch": ("lstm", "torch"),
          "geo_lstm_onnx": ("geo-lstm", "onnx"), "geo_lstm_torch": ("geo-lstm", "torch")}


def _windows(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (rng.random((n, 1, WINDOW_T, N_ANCHORS), dtype=np.float32),
            rng.random((n, 1, WINDOW_T, 3), dtype=np.float32))


def _shipped(kind: str) -> Path | None:
    from hrc_localizer.learned.manifest import models_dir, read_manifest
    path = models_dir() / f"{kind}-paper-lab.onnx"
    try:
        return path if path.is_file() and read_manifest(path).kind == kind else None
    except Exception:  # noqa: BLE001 - a broken shipped model just means "export one"
        return None


def _onnx_durations(kind: str, r: np.ndarray, p: np.ndarray, tmp: Path) -> list[int]:
    from hrc_localizer.learned.runtime import make_session
    path = _shipped(kind)
    if path is None:
        if importlib.util.find_spec("torch") is None:
            return []
        from hrc_localizer.learned import model_torch as mt
        path = tmp / f"{kind}.onnx"
        mt.export_onnx(mt.build(kind, N_ANCHORS, seed=0), N_ANCHORS, WINDOW_T, path)
    sess = make_session(path)
    out = sess.get_outputs()[0].name
    geo = kind == "geo-lstm"
    durations = []
    for i in range(len(r)):
        t0 = time.perf_counter_ns()
        sess.run([out], {"ranges": r[i], "prior": p[i]} if geo else {"ranges": r[i]})
        durations.append(time.perf_counter_ns() - t0)
    return durations


def _torch_durations(kind: str, r: np.ndarray, p: np.ndarray) -> list[int]:
    import torch
    from hrc_localizer.learned import model_torch as mt
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model = mt.build(kind, N_ANCHORS, seed=0).eval()
        geo = kind == "geo-lstm"
        durations = []
        with torch.inference_mode():
            for i in range(len(r)):
                t0 = time.perf_counter_ns()
                # from_numpy is part of the per-tick cost, as the ORT call converts its numpy input too
                x = torch.from_numpy(r[i])
                model(x, torch.from_numpy(p[i])) if geo else model(x)
                durations.append(time.perf_counter_ns() - t0)
        return durations
    finally:
        torch.set_num_threads(threads)


def bench_stages(n: int = 2000) -> dict[str, list[int] | str]:
    """Per-call durations (ns) of `n` calls per stage: lstm_onnx, lstm_torch, geo_lstm_onnx, geo_lstm_torch.
    Torch stages are the string "skipped: PyTorch not installed" without torch; warm-up calls excluded."""
    warm = min(50, n)
    r, p = _windows(n + warm)
    has_torch = importlib.util.find_spec("torch") is not None
    out: dict[str, list[int] | str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for stage, (kind, engine) in STAGES.items():
            if engine == "torch":
                out[stage] = _torch_durations(kind, r, p)[warm:] if has_torch else TORCH_SKIPPED
            else:
                d = _onnx_durations(kind, r, p, Path(tmp))
                out[stage] = d[warm:] if d else "skipped: no shipped model and PyTorch not installed to export one"
    return out


if __name__ == "__main__":
    for name, d in bench_stages().items():
        if isinstance(d, str):
            print(f"{name:16s} {d}")
        else:
            a = np.array(d) / 1e3
            print(f"{name:16s} median {np.median(a):7.1f} us  p99 {np.percentile(a, 99):7.1f} us  n {len(a)}")
