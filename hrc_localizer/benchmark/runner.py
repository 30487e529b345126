"""Run a suite: simulate each (scenario, seed), build the cell an integrator would have after
calibration, localise with every method, and score every tick against truth with `metrics`.

Everything stays in memory (a few MB): the per-tick traces feed the Wilcoxon tests and the plots.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from hrc_localizer.benchmark import metrics as bm
from hrc_localizer.benchmark.progress import Progress
from hrc_localizer.benchmark.suites import Suite, group_units
from hrc_localizer.errors import InputError

# Table order: the paper's Table III rows, then the non-learned robust filter and the recommended one.
METHODS = ("geo-lstm", "wls", "lskf", "sgl", "lstm", "robust-ekf", "recommended")
REFERENCES = ("geo-lstm", "recommended")  # improvements and Wilcoxon p are reported for these


@dataclass
class Trace:
    """One method on one unit: tick times (ns), positions (m), covariances (m^2), statuses, and the
    scored per-tick error vectors (m) with their squared Mahalanobis distances."""

    t_ns: np.ndarray
    p_m: np.ndarray
    cov_m2: np.ndarray
    status: np.ndarray
    err_m: np.ndarray
    m2: np.ndarray
    scored: np.ndarray

    @property
    def err3_m(self) -> np.ndarray:
        return np.sqrt(np.sum(self.err_m ** 2, axis=1))


@dataclass
class Unit:
    scenario: str
    seed: int
    truth_t_ns: np.ndarray
    truth_p_m: np.ndarray
    traces: dict[str, Trace] = field(default_factory=dict)


@dataclass
class MethodInfo:
    name: str
    status: str = "ok"          # "ok" or "skipped"
    reason: str = ""
    description: str = ""
    model_sha256: dict[str, str] = field(default_factory=dict)
    model_training: dict[str, dict] = field(default_factory=dict)  # manifest "training" block per model


@dataclass
class BenchmarkRun:
    suite: Suite
    seeds: list[int]
    methods: list[str]
    info: dict[str, MethodInfo]
    units: list[Unit]
    groups: list[tuple[str, list[tuple[str, int]]]]
    seed_warnings: list[str] = field(default_factory=list)


def _sha256s(est) -> dict[str, str]:
    """Model sha256s of an estimator (and of any learned estimator inside it), when it exposes them."""
    out = {}
    seen = set()
    stack = [("", est)]
    while stack:
        prefix, obj = stack.pop()
        if id(obj) in seen or obj is None:
            continue
        seen.add(id(obj))
        sha = getattr(obj, "sha256", None)
        if isinstance(sha, str):
            out[getattr(obj, "method", prefix or "model")] = sha
        for k, v in getattr(obj, "__dict__", {}).items():
            if hasattr(v, "step") and hasattr(v, "method"):
                stack.append((k, v))
    return out


def _trainings(est) -> dict[str, dict]:
    """{model kind: manifest training block (scenarios, seeds, epochs)} of the learned models in `est`."""
    out = {}
    for obj in [est, *[v for v in getattr(est, "__dict__", {}).values() if hasattr(v, "step")]]:
        man = getattr(getattr(obj, "model", None), "manifest", None)
        if man is not None and isinstance(getattr(man, "training", None), dict):
            out[man.kind] = {k: man.training.get(k) for k in ("scenarios", "train_seeds", "val_seeds", "epochs",
                                                              "logs") if k in man.training}
    return out


def build_estimator(method: str, cell):
    """(estimator, description). `InputError` when it cannot be built (e.g. no model for this cell)."""
    from hrc_localizer.methods import METHODS, build, resolve
    spec = resolve(method, cell)
    return build(spec, cell), spec.description if method == "recommended" else METHODS[method]


def _trace(estimates, truth_t_ns, truth_p_m) -> Trace:
    t = np.array([e.t_ns for e in estimates], dtype=np.int64)
    p = np.array([e.p_m for e in estimates], dtype=float).reshape(-1, 3)
    c = np.array([e.cov_m2 for e in estimates], dtype=float).reshape(-1, 3, 3)
    s = np.array([str(e.status) for e in estimates])
    err, ok = bm.scored_errors(t, p, truth_t_ns, truth_p_m)
    return Trace(t, p, c, s, err, bm.mahalanobis2(err, c[ok]), ok)


def run_suite(suite: Suite, seeds: Sequence[int], methods: Sequence[str] = METHODS, progress: bool = True,
              cell_path: str | None = None, duration_s: float | None = None,
              note: Callable[[str], None] | None = None) -> BenchmarkRun:
    """Simulate and localise every unit of `suite` x `seeds` with `methods`. `duration_s` truncates each
    run (seconds of records; for quick tests). Methods that cannot be built are recorded as skipped."""
    import scenarios
    from firmware_io.records import TruthSample
    from hrc_localizer.cell import load_cell
    from hrc_localizer.pipeline import localize
    from hrc_localizer.scenario_bridge import to_cell_spec

    base = load_cell(cell_path or scenarios.default_cell_path())
    spec = to_cell_spec(base)
    seeds = list(seeds)
    groups = group_units(suite, seeds)
    unit_keys = [(sc, s) for s in seeds for sc in suite.scenarios]
    info = {m: MethodInfo(m) for m in methods}
    units: list[Unit] = []
    with Progress(len(unit_keys) * len(methods), f"benchmark {suite.name}", progress) as bar:
        for scenario, seed in unit_keys:
            run = scenarios.simulate(scenario, seed, spec)
            cell = base.with_offsets({a: (o, run.calibration_sd_m, run.range_sd_m)
                                      for a, o in run.calibrated_offsets_m.items()})
            recs = list(run.records)
            if duration_s is not None:
                t_end = recs[0].t_ns + int(duration_s * 1e9)
                recs = [r for r in recs if r.t_ns <= t_end]
            truth = [r for r in recs if isinstance(r, TruthSample)]
            tt = np.array([r.t_ns for r in truth], dtype=np.int64)
            tp = np.array([r.p_m for r in truth], dtype=float).reshape(-1, 3)
            sensor = [r for r in recs if not isinstance(r, TruthSample)]
            unit = Unit(scenario, seed, tt, tp)
            for method in methods:
                bar.update(f"{scenario}/{seed} {method}")
                mi = info[method]
                if mi.status == "skipped":
                    continue
                try:
                    est, desc = build_estimator(method, cell)
                except InputError as exc:
                    mi.status, mi.reason = "skipped", str(exc)
                    if note:
                        note(f"note: {method} skipped: {exc}")
                    continue
                mi.description = mi.description or desc
                mi.model_sha256.update(_sha256s(est))
                mi.model_training.update(_trainings(est))
                unit.traces[method] = _trace(localize(sensor, cell, est), tt, tp)
            units.append(unit)
    return BenchmarkRun(suite, seeds, list(methods), info, units, groups)


# ----------------------------------------------------------------------------------------------- scoring

def _pooled(units: list[Unit], keys: list[tuple[str, int]], method: str) -> tuple[np.ndarray, np.ndarray] | None:
    by_key = {(u.scenario, u.seed): u for u in units}
    tr = [by_key[k].traces.get(method) for k in keys if k in by_key]
    if not tr or any(t is None for t in tr):
        return None
    return np.concatenate([t.err_m for t in tr]), np.concatenate([t.m2 for t in tr])


def score(run: BenchmarkRun) -> dict:
    """Per-unit, per-run and average metrics, improvements and Wilcoxon p (JSON-ready dict parts)."""
    ok_methods = [m for m in run.methods if run.info[m].status == "ok"]
    unit_rows = []
    for u in run.units:
        unit_rows.append({"scenario": u.scenario, "seed": u.seed,
                          "metrics": {m: {**bm.summary(t.err_m, t.m2), "n_ticks": int(len(t.t_ns)),
                                          "n_lost": int(np.sum(t.status == "lost"))}
                                      for m, t in u.traces.items()}})
    runs = []
    for label, keys in run.groups:
        pooled = {m: _pooled(run.units, keys, m) for m in ok_methods}
        pooled = {m: v for m, v in pooled.items() if v is not None}
        ms = {m: bm.summary(e, m2) for m, (e, m2) in pooled.items()}
        for ref in REFERENCES:
            if ref not in ms:
                continue
            ref_err3 = np.sqrt(np.sum(pooled[ref][0] ** 2, axis=1))
            for m in ms:
                if m == ref:
                    continue
                ms[m][f"improvement_of_{ref}"] = bm.improvement(ms[ref]["rmse_3d_m"], ms[m]["rmse_3d_m"])
                ms[m][f"ranksum_p_vs_{ref}"] = bm.ranksum_p(ref_err3, np.sqrt(np.sum(pooled[m][0] ** 2, axis=1)))
        runs.append({"label": label, "units": [list(k) for k in keys], "metrics": ms})
    average: dict = {}
    for m in ok_methods:
        per = [r["metrics"][m] for r in runs if m in r["metrics"]]
        if not per:
            continue
        avg = {}
        for k in per[0]:
            vals = [p[k] for p in per if k in p]
            if k.startswith("ranksum_p"):
                avg[f"max_{k}"] = max(vals)      # the weakest of the per-run tests
            elif k != "n_scored":
                avg[k] = float(np.mean(vals))
        avg["n_scored"] = int(sum(p["n_scored"] for p in per))
        allp = _pooled(run.units, [k for _, ks in run.groups for k in ks], m)
        if allp is not None:
            avg["pooled"] = bm.summary(*allp)
        average[m] = avg
    return {"units": unit_rows, "runs": runs, "average": average}


# ----------------------------------------------------------------------------------------------- targets

# (name, reference, other, kind, threshold): kind "improvement" -> avg improvement >= threshold;
# "coverage" -> pooled coverage_95 of `reference` within threshold (lo, hi).
TARGETS = (
    ("geo-lstm >= 30 % lower 3D RMSE than wls", "geo-lstm", "wls", "improvement", 0.30),
    ("geo-lstm >= 30 % lower 3D RMSE than sgl", "geo-lstm", "sgl", "improvement", 0.30),
    ("geo-lstm >= 25 % lower 3D RMSE than lstm", "geo-lstm", "lstm", "improvement", 0.25),
    ("recommended >= 15 % lower 3D RMSE than geo-lstm", "recommended", "geo-lstm", "improvement", 0.15),
    ("recommended coverage_95 in [0.90, 0.98]", "recommended", None, "coverage", (0.90, 0.98)),
)


def check_targets(scores: dict, info: dict[str, MethodInfo]) -> list[dict]:
    """Pass/fail of every target on the average block (improvement: mean of the per-run improvements,
    the paper's convention; coverage: pooled over every scored tick). `pass` is None when a method
    needed for the target was skipped or not requested."""
    avg = scores["average"]
    out = []
    for name, ref, other, kind, thr in TARGETS:
        row = {"target": name, "threshold": thr, "value": None, "pass": None, "note": ""}
        missing = [m for m in (ref, other) if m is not None and m not in avg]
        if missing:
            row["note"] = "not measured: " + ", ".join(
                f"{m} {info[m].status if m in info else 'not requested'}" for m in missing)
            if any(m in info and info[m].reason for m in missing):
                row["note"] += " (reasons at the top)"
        elif kind == "improvement":
            v = avg[other].get(f"improvement_of_{ref}")
            row["value"] = v
            row["pass"] = bool(v is not None and math.isfinite(v) and v >= thr)
        else:
            v = avg[ref].get("pooled", {}).get("coverage_95")
            row["value"] = v
            row["pass"] = bool(v is not None and thr[0] <= v <= thr[1])
        out.append(row)
    return out
