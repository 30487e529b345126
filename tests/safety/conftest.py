"""The safety attack suite's shared pieces: the lunge (a 1.8 m/s approach at the moving arm, paper cell,
seed 1) as clean records, and a runner that drives the whole runtime with a record stream (headless: the
same code as `run --log`, no recording) and returns its summary and loop trace."""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pytest

REACTION_TIME_S = 0.15   # T_r that S_p assumes (SsmParams.t_r_s): a gross fault must be seen within it
ANCHOR_MAP_BUDGET_S = 2.0
ATTACK_START_S = 10.4    # just before the lunge (the hand moves faster than 1 m/s from 10.8 s to 13.2 s)
ATTACK_END_S = 14.0


@dataclass
class AttackRun:
    summary: dict
    trace: object

    def first_not_ok_after(self, t_s: float) -> float | None:
        """Seconds from `t_s` to the first localizer tick whose hand status is not ok (None: never)."""
        t = np.asarray(self.trace.est_t_ns) / 1e9
        bad = [ti for ti, st in zip(t, self.trace.est_status) if ti >= t_s and st != "ok"]
        return bad[0] - t_s if bad else None

    def first_reduced_after(self, t_s: float) -> float | None:
        """Seconds from `t_s` to the first monitor tick with the scale below 1 (None: never)."""
        t = np.asarray(self.trace.t_ns) / 1e9
        s = np.asarray(self.trace.scale)
        k = np.flatnonzero((t >= t_s) & (s < 1.0))
        return float(t[k[0]] - t_s) if len(k) else None


@functools.lru_cache(maxsize=None)
def lunge_world():
    """(cell with the simulated calibration and its [robot], records with truth) of lunge seed 1."""
    import scenarios
    from hrc_localizer.cell import load_cell
    from hrc_localizer.scenario_bridge import to_cell_spec
    base = load_cell(scenarios.default_cell_path())
    sim = scenarios.simulate("lunge", 1, to_cell_spec(base), duration_s=16.0)
    cell = base.with_offsets({a: (o, sim.calibration_sd_m, sim.range_sd_m) for a, o in sim.calibrated_offsets_m.items()})
    return cell, tuple(sim.records)


def run_records(records, method: str | None = None) -> AttackRun:
    from hrc_localizer.runtime.headless import run_headless
    from hrc_localizer.runtime.inputs import RunOptions, records_inputs
    cell, _ = lunge_world()
    traces: list = []
    summary = run_headless(records_inputs(RunOptions(scenario=None, method=method), cell, list(records), "attack"),
                           trace_out=traces)
    return AttackRun(summary, traces[0])


@pytest.fixture(scope="session")
def clean_run() -> AttackRun:
    return run_records(lunge_world()[1])
