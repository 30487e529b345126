"""The `parameter-folds` suite: how the recommended estimator's parameters were chosen, reproducibly.

Units: every real recording of the `real-logs` suite (calibrated on one half, scored on the other, both
folds pooled) and simulated drill tasks on the *tuning* seeds (1-2: training seeds, never the benchmark's
held-out seeds >= 100), once with the IMU and once without it (hands without an IMU, as in the RCV logs).
Candidates: a small grid over the parameters that decide behaviour on data we were not tuned on (slow
range errors, the NLOS rule, the process noise without an IMU).

Score of a candidate on a unit (lower is better): the mean of its RMSE and P95 relative to the plain
per-epoch fix on the same unit, plus `COVERAGE_WEIGHT` times the distance of its 95 % coverage from the
[0.90, 0.98] band. Leave-one-recording-out: for each real recording (layouts of one log leave together)
and for the simulation as a whole, the candidate with the lowest mean score on every *other* unit is
chosen and its numbers on the held-out unit are reported. The defaults are the candidate the folds choose
(docs/real-data.md shows every fold); a candidate chosen by one recording alone would be tuned on it.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hrc_localizer.benchmark import metrics as bm
from hrc_localizer.benchmark.real_logs import (DEFAULT_DATASETS, PLAIN_FRONTEND, Prepared, Refused, discover,
                                               prepare, run_method, summarise)
from hrc_localizer.frontend import FrontendParams

TUNING_SEEDS = (1, 2)                 # training seeds of the learned models; never the benchmark's
SIM_SCENARIOS = ("task1", "task2", "task3")
COVERAGE_WEIGHT = 1.0                 # score per unit of coverage outside the band (0.1 outside: +0.1)
COVERAGE_BAND = (0.90, 0.98)
SIMULATION = "simulation"             # the group name of the simulated units

# name -> values tried; the first value of each is the shipped default (docs/real-data.md says why)
GRID = {
    "slow_range_fraction": (0.7, 0.0),
    "nlos_bias_threshold": (1.0, math.inf),
    "accel_sd_no_imu_mps2": (0.7, 1.5, 3.0),
}


@dataclass(frozen=True)
class Candidate:
    name: str
    settings: dict = field(default_factory=dict, hash=False, compare=False)

    def make(self):
        """Estimator factory (cell -> estimator) of this candidate: the supervised robust EKF."""
        from hrc_localizer.estimators.fused import SnapshotSupervisor, SupervisorParams
        from hrc_localizer.estimators.robust_ekf import RobustEkf, RobustEkfParams
        kw = {k: v for k, v in self.settings.items() if k != "supervisor"}
        if "nlos_bias_threshold" in kw and math.isinf(kw["nlos_bias_threshold"]):
            kw.pop("nlos_bias_threshold")
            kw["nlos_tau_s"] = 0.0
        params = RobustEkfParams(**kw)
        sup = SupervisorParams(enabled=bool(self.settings.get("supervisor", True)))
        return lambda cell: SnapshotSupervisor(RobustEkf(cell, params), sup)


def candidates(grid: dict = GRID) -> list[Candidate]:
    keys = list(grid)
    out = []
    for values in itertools.product(*(grid[k] for k in keys)):
        settings = dict(zip(keys, values))
        out.append(Candidate(", ".join(f"{k}={v}" for k, v in settings.items()), settings))
    return out


@dataclass
class Unit:
    """One scoring unit: a real recording (prepared) or a simulated set (runs of (cell, records, truth))."""

    name: str
    group: str
    prepared: Prepared | None = None
    sim_runs: list = field(default_factory=list)


def simulated_units(seeds=TUNING_SEEDS, scenarios=SIM_SCENARIOS) -> list[Unit]:
    """Drill tasks on `seeds` with and without the IMU, each as one unit of pooled runs."""
    import scenarios as sim
    from firmware_io.records import ImuSample, TruthSample
    from hrc_localizer.cell import load_cell
    from hrc_localizer.scenario_bridge import to_cell_spec
    base = load_cell(sim.default_cell_path())
    spec = to_cell_spec(base)
    with_imu, without = [], []
    for seed in seeds:
        for sc in scenarios:
            run = sim.simulate(sc, seed, spec)
            cell = base.with_offsets({a: (o, run.calibration_sd_m, run.range_sd_m) for a, o in run.calibrated_offsets_m.items()})
            recs = list(run.records)
            truth = [r for r in recs if isinstance(r, TruthSample)]
            tt = np.array([r.t_ns for r in truth], np.int64)
            tp = np.array([r.p_m for r in truth], float).reshape(-1, 3)
            sensors = [r for r in recs if not isinstance(r, TruthSample)]
            with_imu.append((cell, sensors, tt, tp))
            without.append((cell, [r for r in sensors if not isinstance(r, ImuSample)], tt, tp))
    label = f"{','.join(scenarios)} seeds {','.join(map(str, seeds))}"
    return [Unit(f"sim drill tasks ({label}, IMU)", SIMULATION, sim_runs=with_imu),
            Unit(f"sim drill tasks ({label}, no IMU)", SIMULATION, sim_runs=without)]


def _sim_summary(unit: Unit, make: Callable, frontend: FrontendParams) -> dict:
    from hrc_localizer.pipeline import localize
    errs, m2s = [], []
    for cell, records, tt, tp in unit.sim_runs:
        out = localize(records, cell, make(cell), frontend_params=frontend)
        t = np.array([e.t_ns for e in out], np.int64)
        p = np.array([e.p_m for e in out], float).reshape(-1, 3)
        c = np.array([e.cov_m2 for e in out], float).reshape(-1, 3, 3)
        err, ok = bm.scored_errors(t, p, tt, tp)
        errs.append(err)
        m2s.append(bm.mahalanobis2(err, c[ok]))
    e, m2 = np.concatenate(errs), np.concatenate(m2s)
    n = np.sqrt(np.sum(e * e, axis=1))
    return {**bm.summary(e, m2), "over_0_3m": float(np.mean(n > 0.3))}


def unit_summary(unit: Unit, make: Callable, frontend: FrontendParams = FrontendParams()) -> dict:
    if unit.prepared is not None:
        return summarise(run_method(unit.prepared, (make, frontend)))
    return _sim_summary(unit, make, frontend)


def score(summary: dict, plain: dict) -> float:
    """Lower is better (module docstring)."""
    ratio = 0.5 * (summary["rmse_3d_m"] / plain["rmse_3d_m"] + summary["p95_m"] / plain["p95_m"])
    cov = summary.get("coverage_95", float("nan"))
    miss = max(COVERAGE_BAND[0] - cov, cov - COVERAGE_BAND[1], 0.0) if math.isfinite(cov) else 1.0
    return ratio + COVERAGE_WEIGHT * miss


@dataclass
class FoldsResult:
    units: list[str]
    groups: list[str]
    candidates: list[str]
    plain: list[dict]                  # per unit
    table: list[list[dict]]            # [candidate][unit] summaries
    scores: np.ndarray                 # (candidates, units)
    folds: list[dict]                  # per held-out group: chosen candidate and its held-out numbers
    refused: list[dict]


def run_folds(datasets_dir=DEFAULT_DATASETS, grid: dict = GRID, seeds=TUNING_SEEDS,
              progress: Callable[[str], None] | None = None) -> FoldsResult:
    from hrc_localizer.methods import make_estimator
    units, refused = [], []
    for rec in discover(datasets_dir):
        prep = prepare(rec)
        if isinstance(prep, Refused):
            refused.append({"name": rec.name, "reason": prep.reason})
        else:
            units.append(Unit(rec.name, rec.group, prepared=prep))
    units += simulated_units(seeds)
    plain = [unit_summary(u, lambda c: make_estimator("wls", c), PLAIN_FRONTEND) for u in units]
    cands = candidates(grid)
    table = []
    for k, cand in enumerate(cands):
        if progress:
            progress(f"candidate {k + 1}/{len(cands)}: {cand.name}")
        table.append([unit_summary(u, cand.make()) for u in units])
    scores = np.array([[score(s, p) for s, p in zip(row, plain)] for row in table])
    groups = [u.group for u in units]
    folds = []
    for g in dict.fromkeys(groups):
        held = [i for i, gi in enumerate(groups) if gi == g]
        rest = [i for i, gi in enumerate(groups) if gi != g]
        chosen = int(np.argmin(scores[:, rest].mean(axis=1)))
        folds.append({"held_out": g, "chosen": cands[chosen].name, "chosen_index": chosen,
                      "units": {units[i].name: {"candidate": table[chosen][i], "plain": plain[i],
                                                 "score": float(scores[chosen, i]),
                                                 "best_possible_score": float(scores[:, i].min())}
                                for i in held}})
    return FoldsResult([u.name for u in units], groups, [c.name for c in cands], plain, table, scores, folds, refused)


def _f(x, fmt="{:.3f}") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def table_lines(res: FoldsResult) -> list[str]:
    lines = ["| held out | chosen on the other units | unit | RMSE (plain) | P95 (plain) | cov95 | score (best any candidate) |",
             "|---|---|---|---|---|---|---|"]
    for f in res.folds:
        for name, u in f["units"].items():
            c, p = u["candidate"], u["plain"]
            lines.append(f"| {f['held_out']} | {f['chosen']} | {name} | {_f(c['rmse_3d_m'])} ({_f(p['rmse_3d_m'])}) | "
                         f"{_f(c['p95_m'])} ({_f(p['p95_m'])}) | {_f(c.get('coverage_95'), '{:.2f}')} | "
                         f"{u['score']:.3f} ({u['best_possible_score']:.3f}) |")
    chosen = {f["chosen"] for f in res.folds}
    lines += ["", f"Candidates: {len(res.candidates)}; distinct choices over the folds: {len(chosen)}."]
    mean = res.scores.mean(axis=1)
    order = np.argsort(mean)[:5]
    lines += ["", "Best candidates by the mean score over every unit:", ""]
    lines += [f"{k + 1}. {res.candidates[i]}: {mean[i]:.3f}" for k, i in enumerate(order)]
    for r in res.refused:
        lines.append(f"- refused: {r['name']}: {r['reason']}")
    return lines


def write_outputs(out_dir, res: FoldsResult, command: str = "") -> dict:
    """results.json (every candidate on every unit, every fold) and table.md into `out_dir`."""
    import json
    from pathlib import Path

    from hrc_localizer.benchmark.report import git_state, json_safe, versions
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    doc = {"suite": "parameter-folds", "command": command, "versions": versions(), "git": git_state(),
           "grid": {k: list(v) for k, v in GRID.items()}, "units": res.units, "groups": res.groups,
           "candidates": res.candidates, "plain": res.plain, "table": res.table, "scores": res.scores.tolist(),
           "folds": res.folds, "refused": res.refused}
    (d / "results.json").write_text(json.dumps(json_safe(doc), indent=1) + "\n", encoding="utf-8")
    head = ["### Benchmark `parameter-folds`", "", f"Command: `{command}`" if command else "", ""]
    (d / "table.md").write_text("\n".join(head + table_lines(res)) + "\n", encoding="utf-8")
    return {"results": d / "results.json", "table": d / "table.md"}
