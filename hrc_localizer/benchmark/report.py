"""Writers: `results.json` (everything) and `table.md` (Table III form, per run and averaged, with the
paper's numbers beside the measured ones and a pass/fail line per target)."""
from __future__ import annotations

import hashlib
import json
import math
import platform
from datetime import datetime, timezone
from pathlib import Path

from hrc_localizer.benchmark.paper import paper_rmse
from hrc_localizer.benchmark.runner import REFERENCES, BenchmarkRun

SIGNIFICANT_P = 0.005  # the paper's "***"

DISPLAY = {"geo-lstm": "Geo-LSTM", "wls": "WLS", "lskf": "LS-KF", "sgl": "SGL", "lstm": "LSTM",
           "robust-ekf": "robust-EKF", "recommended": "recommended"}


def json_safe(x):
    """JSON-safe copy: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def versions() -> dict:
    import numpy
    import scipy
    from hrc_localizer import __version__
    v = {"hrc_localizer": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
         "scipy": scipy.__version__}
    try:
        import onnxruntime
        v["onnxruntime"] = onnxruntime.__version__
    except ImportError:
        pass
    return v


def _scenario_fingerprints(run: BenchmarkRun) -> dict:
    """sha256 of each scenario's data file (so a result names the simulator version it came from)."""
    out = {}
    try:
        import scenarios
        data = Path(scenarios.__file__).parent / "data"
        for sc in run.suite.scenarios:
            f = data / f"{sc}.toml"
            if f.is_file():
                out[sc] = hashlib.sha256(f.read_bytes()).hexdigest()
        for shared in ("sensors.toml", "world.toml", "body.toml"):
            f = data / shared
            if f.is_file():
                out[shared] = hashlib.sha256(f.read_bytes()).hexdigest()
    except ImportError:
        pass
    return out


def git_state() -> dict:
    """Commit of the source tree and the tracked files modified in it (numbers depend on both)."""
    import subprocess
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return {}
    if head.returncode != 0:
        return {}
    return {"commit": head.stdout.strip(), "modified": [ln[3:] for ln in dirty.stdout.splitlines()]}


def results_dict(run: BenchmarkRun, scores: dict, targets: list[dict], command: str = "") -> dict:
    return json_safe({
        "suite": run.suite.name, "suite_description": run.suite.description,
        "seeds": run.seeds, "scenarios": list(run.suite.scenarios),
        "command": command, "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "versions": versions(), "git": git_state(), "scenario_data_sha256": _scenario_fingerprints(run),
        "reference_methods": list(REFERENCES),
        "methods": {m: run.info[m].__dict__ for m in run.methods},
        "seed_warnings": run.seed_warnings,
        "metric_definitions": {
            "rmse_3d_m": "sqrt(mean(|p_est - p_truth|^2)) over scored ticks (truth linearly interpolated, "
                         "both neighbours within 0.1 s)",
            "iqr_m": "75th - 25th percentile of the 3D error (type-7 quantiles)",
            "coverage_95": "fraction of ticks with e^T C^-1 e <= 7.81 (chi2, 3 dof, 95 %)",
            "improvement_of_X": "(RMSE_method - RMSE_X) / RMSE_method (positive: X is better)",
            "ranksum_p_vs_X": "two-sided Wilcoxon rank-sum p of per-tick 3D errors, X vs method",
            "average": "mean over runs of the per-run values (the paper's convention); 'pooled': every tick"},
        **scores, "targets": targets,
    })


def _f(x, fmt="{:.3f}") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _p(x) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    s = "<1e-300" if x < 1e-300 else f"{x:.1e}"
    return s + (" ***" if x < SIGNIFICANT_P else "")


def _pct(x) -> str:
    return _f(x, "{:+.1%}") if x is not None and math.isfinite(x) else "–"


def _block(rows: dict, suite: str, run_index: int | None, methods: list[str], avg: bool) -> list[str]:
    refs = [r for r in REFERENCES if r in rows]
    head = ["Algorithm", "3D RMSE (m)", "x", "y", "z", "median", "IQR", "P95", "cov95"]
    for r in refs:
        head += [f"impr. of {DISPLAY[r]}", ("max p" if avg else "p") + f" vs {DISPLAY[r]}"]
    head += ["paper 3D RMSE", "paper impr. of Geo-LSTM"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    paper_geo = paper_rmse(suite, "geo-lstm", run_index)
    for m in methods:
        if m not in rows:
            continue
        v = rows[m]
        cells = [DISPLAY.get(m, m), _f(v.get("rmse_3d_m")), _f(v.get("rmse_x_m")), _f(v.get("rmse_y_m")),
                 _f(v.get("rmse_z_m")), _f(v.get("median_m")), _f(v.get("iqr_m")), _f(v.get("p95_m")),
                 _f(v.get("coverage_95"), "{:.2f}")]
        for r in refs:
            key = ("max_" if avg else "") + f"ranksum_p_vs_{r}"
            cells += ["–" if m == r else _pct(v.get(f"improvement_of_{r}")), "–" if m == r else _p(v.get(key))]
        pr = paper_rmse(suite, m, run_index)
        cells.append(_f(pr))
        cells.append(_pct((pr - paper_geo) / pr) if pr is not None and paper_geo is not None and m != "geo-lstm" else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def table_markdown(run: BenchmarkRun, scores: dict, targets: list[dict], command: str = "") -> str:
    suite = run.suite.name
    methods = run.methods
    out = [f"# Benchmark `{suite}`: Table III form", "",
           f"{run.suite.description}. Seeds {', '.join(map(str, run.seeds))} (held out from training); "
           f"runs grouped by {run.suite.group_by}.", ""]
    if command:
        out += [f"Command: `{command}`", ""]
    git = git_state()
    if git:
        mod = git["modified"]
        out += [f"Source: commit {git['commit'][:10]}" + (f" with {len(mod)} modified tracked files "
                                                          f"({', '.join(mod[:6])}{', ...' if len(mod) > 6 else ''})"
                                                          if mod else " (clean)"), ""]
    for m in methods:
        for kind, sha in run.info[m].model_sha256.items():
            tr = run.info[m].model_training.get(kind, {})
            out += [f"- model of {DISPLAY.get(m, m)}: {kind} sha256 {sha[:12]}, trained on seeds "
                    f"{tr.get('train_seeds')} (validation {tr.get('val_seeds')}), {tr.get('epochs')} epochs"]
    for w in run.seed_warnings:
        out += [f"**{w}**", ""]
    skipped = [m for m in methods if run.info[m].status != "ok"]
    for m in skipped:
        out += [f"- **{DISPLAY.get(m, m)} skipped**: {run.info[m].reason}"]
    if "recommended" in run.info and run.info["recommended"].description:
        out += [f"- recommended = {run.info['recommended'].description}"]
    out += ["- improvement = (RMSE_other - RMSE_ref) / RMSE_other; p = Wilcoxon rank-sum of per-tick 3D "
            "errors (*** p < 0.005); cov95 = fraction of ticks inside the 95 % covariance ellipsoid", ""]
    for i, r in enumerate(scores["runs"]):
        out += [f"## {r['label']}", ""] + _block(r["metrics"], suite, i, methods, avg=False) + [""]
    out += [f"## Average over {len(scores['runs'])} runs", "",
            "Mean of the per-run values (improvements too, as in the paper); p column: the largest per-run p.",
            ""] + _block(scores["average"], suite, None, methods, avg=True) + [""]
    out += ["## Per unit (scenario, seed): 3D RMSE (m)", ""]
    present = [m for m in methods if run.info[m].status == "ok"]
    out += ["| scenario | seed | " + " | ".join(DISPLAY.get(m, m) for m in present) + " |",
            "|---|---|" + "---|" * len(present)]
    for u in scores["units"]:
        out.append(f"| {u['scenario']} | {u['seed']} | "
                   + " | ".join(_f(u["metrics"].get(m, {}).get("rmse_3d_m")) for m in present) + " |")
    out += ["", "## Targets", ""]
    for t in targets:
        word = "N/A " if t["pass"] is None else ("PASS" if t["pass"] else "FAIL")
        val = t["value"]
        shown = _f(val, "{:.3f}") if "coverage" in t["target"] else _pct(val)
        out.append(f"- {word} {t['target']}: {shown}" + (f" ({t['note']})" if t["note"] else ""))
    return "\n".join(out) + "\n"


def write_outputs(out_dir: str | Path, run: BenchmarkRun, scores: dict, targets: list[dict],
                  command: str = "") -> dict[str, Path]:
    """Write results.json and table.md into `out_dir` (created); returns their paths."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    res = d / "results.json"
    res.write_text(json.dumps(results_dict(run, scores, targets, command), indent=1) + "\n", encoding="utf-8")
    tab = d / "table.md"
    tab.write_text(table_markdown(run, scores, targets, command), encoding="utf-8")
    return {"results": res, "table": tab}
