"""`bench`: per-stage timing of the localisation and safety ticks (median, p99, max in microseconds)."""
from __future__ import annotations

import importlib
import json
import platform

import numpy as np

from hrc_localizer.cli._common import note, output_path, positive_int

COMMAND = "bench"
HELP = "time every stage of the 20 Hz localisation tick and the 1 kHz safety tick (median, p99, max in us)"
DESCRIPTION = HELP + """

Stages come from each package's bench module: hrc_localizer.bench (height, sgl, wls, lskf, robust_ekf,
recommended), hrc_localizer.bench_loop (tick_localizer: one whole 20 Hz tick of the real loop with MCAP
logging; tick_monitor_loop: its 1 kHz tick with logging; scene), hrc_localizer.learned.bench (lstm/geo-lstm with ONNX Runtime and PyTorch side by side),
robot_bridge.bench (separation, speed scale, trajectory step, tick_monitor) and firmware_io.bench (parsing).
A stage whose optional dependency is missing is reported as skipped. Timing is wall clock on a shared
machine: compare the ratios within one run (they are printed at the end)."""

# (module, callable, description): each returns {stage: [durations_ns] | "skipped: why"}
SOURCES = [
    ("hrc_localizer.bench", "localizer_stages", "localizer"),
    ("hrc_localizer.bench_loop", "runtime_stages", "cell loop (simulated task2, MCAP logging)"),
    ("hrc_localizer.learned.bench", "bench_stages", "learned inference"),
    ("robot_bridge.bench", "bench_stages", "safety monitor"),
    ("firmware_io.bench", "bench_stages", "parsers"),
]
RATIOS = [("wls", "sgl", "SGL speed-up over WLS (target >= 3x)"),
          ("lstm_torch", "lstm_onnx", "LSTM: ONNX Runtime speed-up over PyTorch eager (target >= 3x)"),
          ("geo_lstm_torch", "geo_lstm_onnx", "Geo-LSTM: ONNX Runtime speed-up over PyTorch eager (target >= 3x)"),
          ("separation_meshes", "separation_capsules", "capsules speed-up over meshes (target >= 20x)")]


def add_arguments(p) -> None:
    p.add_argument("--json", metavar="OUT.json", help="write {machine, stages: {stage: {median_us, p99_us, max_us, n}}}")
    p.add_argument("-n", type=positive_int, default=2000, help="calls per stage for the per-call benchmarks (default 2000)")


def summarise(durations_ns) -> dict:
    if isinstance(durations_ns, str):
        return {"skipped": durations_ns}
    us = np.asarray(durations_ns, dtype=float) / 1e3
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()), "n": int(len(us))}


def run(args) -> int:
    json_out = output_path(args.json, "JSON file") if args.json else None
    stages: dict[str, dict] = {}
    notes = []
    for i, (module_name, fn_name, label) in enumerate(SOURCES, start=1):
        note(f"[{i}/{len(SOURCES)}] {label} ...")
        try:
            fn = getattr(importlib.import_module(module_name), fn_name)
        except (ImportError, AttributeError) as exc:
            notes.append(f"{label}: skipped ({exc})")
            continue
        result = fn() if fn_name in ("localizer_stages", "runtime_stages") else fn(args.n)
        if isinstance(result, tuple):
            result, source = result
            notes.append(f"{label}: inputs = {source}")
        for stage, durations in result.items():
            if isinstance(durations, (list, str, tuple)) or hasattr(durations, "__len__"):
                stages[stage] = summarise(durations)
    machine = f"{platform.node()} {platform.machine()} {platform.processor() or ''} python {platform.python_version()}".strip()
    print(f"{'stage':24s} {'median_us':>10s} {'p99_us':>10s} {'max_us':>10s} {'n':>7s}")
    for stage, s in stages.items():
        if "skipped" in s:
            print(f"{stage:24s} {s['skipped']}")
        else:
            print(f"{stage:24s} {s['median_us']:10.1f} {s['p99_us']:10.1f} {s['max_us']:10.1f} {s['n']:7d}")
    for slow, fast, label in RATIOS:
        a, b = stages.get(slow, {}), stages.get(fast, {})
        if "median_us" in a and "median_us" in b:
            print(f"{label}: {a['median_us'] / b['median_us']:.1f}x (median), {a['p99_us'] / b['p99_us']:.1f}x (p99)")
    extra = {}
    try:
        from firmware_io.bench import throughput
        extra["parse_throughput"] = tp = throughput()
        print(f"parsing: {tp['measured_combined_bytes_per_s'] / 1e6:.1f} MB/s for the tag + base mix = "
              f"{tp['factor_vs_line_rate']:.0f}x their combined line rate at 921600 baud (target >= 10x)")
    except ImportError as exc:
        notes.append(f"parse throughput: skipped ({exc})")
    for n in notes:
        print(n)
    if json_out:
        json_out.write_text(json.dumps({"machine": machine, "stages": stages, "notes": notes, **extra}, indent=1))
        note(f"wrote {json_out}")
    return 0
