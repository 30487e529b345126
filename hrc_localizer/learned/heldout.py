"""Held-out accuracy of the learned models against the classical estimators on simulator seeds that no
training used (default 100-102, the benchmark's range), scored with `hrc_localizer.evaluate.metrics`.

    python -m hrc_localizer.learned.heldout [--scenarios task1,task2,task3] [--seeds 100-102] [--json OUT]

Each run is localised with the cell file `simulate` would write for it (the run's calibrated range
offsets), exactly as `simulate` + `locate` + `evaluate` would do. The official Table III numbers come from
`benchmark`; this is the learned-model engineer's independent check.
"""
from __future__ import annotations

import argparse
import json
from typing import Sequence

import numpy as np

from firmware_io.records import TruthSample
from hrc_localizer.cell import Cell, load_cell
from hrc_localizer.methods import make_estimator
from hrc_localizer.evaluate import Track, metrics
from hrc_localizer.pipeline import localize

METHODS = ("wls", "sgl", "lskf", "lstm", "geo-lstm")


def evaluate_runs(cell: Cell, scenario_names: Sequence[str], seeds: Sequence[int],
                  methods: Sequence[str] = METHODS, models: dict[str, str] | None = None) -> dict:
    """{scenario: {method: {"per_seed": [rmse_3d_m...], "rmse_3d_m": pooled, "coverage_95": pooled}},
    "sequences": {"seeds": seeds, method: [RMSE pooled over the scenarios of each seed]}} - the paper's
    "Seq k" of Table III is one experiment holding all three drill tasks."""
    import scenarios
    from hrc_localizer.scenario_bridge import to_cell_spec
    models = models or {}
    out: dict = {}
    spec = to_cell_spec(cell)
    for name in scenario_names:
        res = {m: {"per_seed": [], "sq": [], "cov_in": []} for m in methods}
        for seed in seeds:
            run = scenarios.simulate(name, seed, cell=spec)
            c = cell.with_offsets({a: (o, run.calibration_sd_m, run.range_sd_m)
                                   for a, o in run.calibrated_offsets_m.items()})
            recs = [r for r in run.records if not isinstance(r, TruthSample)]
            for m in methods:
                kw = {"model": models[m]} if m in models else {}
                est = localize(recs, c, make_estimator(m, c, **kw))
                mm = metrics(Track.from_estimates(est), *run.truth)
                res[m]["per_seed"].append(round(mm["rmse_3d_m"], 4))
                res[m]["sq"].append((mm["rmse_3d_m"] ** 2, mm["n_scored"]))
                res[m]["cov_in"].append((mm.get("coverage_95", float("nan")), mm["n_scored"]))
        out[name] = {}
        out.setdefault("_sq", {})[name] = {m: res[m]["sq"] for m in methods}
        for m in methods:
            sq = np.array(res[m]["sq"])
            cv = np.array(res[m]["cov_in"])
            out[name][m] = {"per_seed": res[m]["per_seed"],
                            "rmse_3d_m": round(float(np.sqrt(np.sum(sq[:, 0] * sq[:, 1]) / np.sum(sq[:, 1]))), 4),
                            "coverage_95": round(float(np.sum(cv[:, 0] * cv[:, 1]) / np.sum(cv[:, 1])), 3)}
    sq = out.pop("_sq")
    # The paper's "Seq k" is one experiment holding all three tasks: pool the tasks of each seed.
    out["sequences"] = {m: [round(float(np.sqrt(sum(sq[n][m][i][0] * sq[n][m][i][1] for n in sq)
                                              / sum(sq[n][m][i][1] for n in sq))), 4) for i in range(len(seeds))]
                        for m in methods}
    out["sequences"]["seeds"] = list(seeds)
    return out


def table(results: dict, ours: str = "geo-lstm") -> str:
    """Markdown: pooled 3D RMSE per scenario and method, and Geo-LSTM's improvement over each."""
    seqs = dict(results.get("sequences", {}))
    seeds = seqs.pop("seeds", [])
    results = {k: v for k, v in results.items() if k != "sequences"}
    methods = list(next(iter(results.values())))
    lines = ["| scenario | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
    for name, r in results.items():
        lines.append(f"| {name} | " + " | ".join(f"{r[m]['rmse_3d_m']:.3f}" for m in methods) + " |")
    for i, seed in enumerate(seeds):
        lines.append(f"| seed {seed}, all scenarios | " + " | ".join(f"{seqs[m][i]:.3f}" for m in methods) + " |")
    if ours in methods:
        lines += ["", f"improvement of {ours} ((other - {ours}) / other):", ""]
        lines.append("| scenario | " + " | ".join(m for m in methods if m != ours) + " |")
        lines.append("|---" * len(methods) + "|")
        rows = [(name, {m: r[m]["rmse_3d_m"] for m in methods}) for name, r in results.items()]
        rows += [(f"seed {seed}, all", {m: seqs[m][i] for m in methods}) for i, seed in enumerate(seeds)]
        for name, r in rows:
            g = r[ours]
            lines.append(f"| {name} | " + " | ".join(f"{(r[m] - g) / r[m]:+.1%}" for m in methods if m != ours) + " |")
    return "\n".join(lines)


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv: Sequence[str] | None = None) -> int:
    import scenarios
    ap = argparse.ArgumentParser(prog="python -m hrc_localizer.learned.heldout", description=__doc__.split("\n\n")[0])
    ap.add_argument("--cell", default=str(scenarios.default_cell_path()))
    ap.add_argument("--scenarios", default="task1,task2,task3")
    ap.add_argument("--seeds", default="100-102")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--lstm-model", default=None)
    ap.add_argument("--geo-lstm-model", default=None)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    seeds = _seeds(a.seeds)
    if min(seeds) < 100:
        print("note: seeds below 100 may overlap the training (1-6) and validation (7-8) seeds")
    models = {k: v for k, v in (("lstm", a.lstm_model), ("geo-lstm", a.geo_lstm_model)) if v}
    res = evaluate_runs(load_cell(a.cell), a.scenarios.split(","), seeds, a.methods.split(","), models)
    print(table(res))
    print("\nper-seed 3D RMSE (m):")
    for name, r in res.items():
        if name == "sequences":
            continue
        for m, v in r.items():
            print(f"  {name:6s} {m:9s} {v['per_seed']}  coverage_95 {v['coverage_95']}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
