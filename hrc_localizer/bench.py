"""Per-stage timing of the 20 Hz localisation tick (a benchmark, never a test).

Inputs: the embedded default scenario (task2 of the paper cell, seed 1). The record stream is first turned into `TickInputs`
(one per 50 ms tick), then each estimator is timed on the same ticks in order, so SGL, WLS, LS-KF and the
recommended filter see identical data in one process. Benchmark code may read the clock.
"""
from __future__ import annotations

import time
from typing import Callable

from firmware_io.records import BaroSample, ImuSample, SensorRecord, TruthSample
from hrc_localizer.cell import Cell
from hrc_localizer.methods import make_estimator, recommended_estimator
from hrc_localizer.frontend import Frontend
from hrc_localizer.pipeline import ticks

def bench_data() -> tuple[Cell, list[SensorRecord], str]:
    """The embedded default scenario: task2 of the paper cell, seed 1, with its calibrated offsets."""
    import scenarios
    from hrc_localizer.cell import load_cell
    from hrc_localizer.scenario_bridge import to_cell_spec
    cell = load_cell(scenarios.default_cell_path())
    run = scenarios.simulate("task2", 1, to_cell_spec(cell))
    cell = cell.with_offsets({a: (o, run.calibration_sd_m, run.range_sd_m) for a, o in run.calibrated_offsets_m.items()})
    return cell, list(run.records), "simulated task2, seed 1"


def _time_sequence(step: Callable, items) -> list[int]:
    clock = time.perf_counter_ns
    out = []
    for it in items:
        t0 = clock()
        step(it)
        out.append(clock() - t0)
    return out


def _height_durations(cell: Cell, records: list[SensorRecord]) -> list[int]:
    """Per tick: feeding that tick's barometer and IMU samples to the height fusion and reading it out."""
    fe = Frontend(cell)
    groups: list[tuple[int, list[SensorRecord]]] = []
    for r in records:
        if isinstance(r, (BaroSample, ImuSample)):
            if not groups or r.t_ns - groups[-1][0] >= 50_000_000:
                groups.append((r.t_ns, []))
            groups[-1][1].append(r)

    def step(group):
        t_ns, recs = group
        for r in recs:
            (fe.height.on_baro if isinstance(r, BaroSample) else fe.height.on_imu)(r)
        fe.height.estimate(t_ns)

    return _time_sequence(step, groups)


def localizer_stages() -> tuple[dict[str, list[int]], str]:
    cell, records, source = bench_data()
    tick_inputs = list(ticks([r for r in records if not isinstance(r, TruthSample)], Frontend(cell)))
    stages: dict[str, list[int]] = {"height": _height_durations(cell, records)}
    estimators = {stage: make_estimator(method, cell)
                  for stage, method in (("sgl", "sgl"), ("wls", "wls"), ("lskf", "lskf"), ("robust_ekf", "robust-ekf"))}
    estimators["recommended"] = recommended_estimator(cell)[0]  # what `locate` runs by default
    for stage, est in estimators.items():
        stages[stage] = _time_sequence(est.step, tick_inputs)
    return stages, source
