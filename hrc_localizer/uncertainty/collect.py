"""`calibrate-uncertainty`: run the safety runs (`benchmark.safety_runs`) uncalibrated on calibration seeds,
gather every monitor tick's true error, the estimator's sigma, Z_d's age term and the hand's status (error
and sigma in the sense the monitor sizes Z_d: along the judged pair's normal with the one-sided quantile,
or on the largest axis with the 3-D one, `runtime.coverage`), fit
the calibration per method and status (`fit.fit_calibration`: every scenario class meeting the target; a
`lost` hand is left out, the monitor stops the robot there whatever Z_d says) and write it, with its
provenance, into the calibration file (other methods' tables, and the other sense's, are kept): `[method.NAME]`
for Z_d on the largest axis, `[along_normal.NAME]` for Z_d along the normal (`model.SECTIONS`), each fitted on
runs whose monitor sizes Z_d in that sense.

The localisation does not depend on the robot (the simulator's arm that occludes anchors follows its
nominal cycle), so the per-tick errors of an uncalibrated run are those of a calibrated one: only Z_d,
and with it the robot's speed, changes.
"""
from __future__ import annotations

import datetime
from collections import defaultdict
from pathlib import Path
from typing import Callable, NamedTuple, Sequence

import numpy as np

from hrc_localizer.benchmark.safety_runs import DURATION_S
from hrc_localizer.uncertainty.fit import Fit, Terms, fit_calibration
from hrc_localizer.uncertainty.model import FORMAT_VERSION, NUMBERS, SECTIONS, SHIPPED_PATH

FIT_TARGET = 0.0005  # the fit leaves at most 0.05 % of each class's ticks outside: half the 0.1 % the
                     # monitor's 99.9 % promises, so that seeds the fit never saw stay below 0.1 %
CALIBRATION_SEEDS = tuple(range(1001, 1004))  # apart from the benchmark's held-out seeds (101..)
OWN_DURATION = "own"  # `calibrate(duration_s=...)`: each scenario's own length
STATUSES = ("ok", "degraded")  # fitted separately (model doc); "lost" keeps its covariance

Gathered = dict[str, dict[str, dict[str, Terms]]]  # estimator name -> status -> scenario class -> Terms


def _z_d_k(z_d_along: str) -> float:
    """The quantile Z_d is sized with: along the normal, or on the largest axis (`MonitorParams.z_d_along`)."""
    from robot_bridge.ssm import SsmParams
    return SsmParams().z_d_k_along if z_d_along == "normal" else SsmParams().z_d_k


def run_terms(run) -> tuple[dict[str, Terms], str]:
    """({status: per-tick Terms}, the estimator's name) of one uncalibrated `SafetyRun`."""
    from hrc_localizer.benchmark.safety_runs import execute
    from hrc_localizer.runtime.coverage import zd_ticks
    traces: list = []
    summary = execute(run, uncertainty="none", trace_out=traces)
    ticks = zd_ticks(traces[0])
    if ticks is None:
        return {}, summary["method"]
    # Z_d = k sigma + v_h age: the age term is what the monitor added to the estimator's k sigma
    age_term = np.maximum(ticks.z_d_m - _z_d_k(traces[0].zd_along) * ticks.sigma_m, 0.0)
    return {st: Terms(ticks.err_m[ticks.status == st], ticks.sigma_m[ticks.status == st],
                      age_term[ticks.status == st]) for st in STATUSES}, summary["method"]


def _run_all(runs, progress: Callable[[str], None], workers: int | None) -> list:
    """`run_terms` of every run, in the order of `runs`: here one by one, or with `workers` on a Dask
    `LocalCluster` (the campaign's; the results are put back in plan order, so the fit is the same)."""
    def label(run) -> str:
        return f"{run.group} seed {run.seed} {run.method}"

    if not workers:
        out = []
        for run in runs:
            out.append(run_terms(run))
            progress(label(run))
        return out
    from distributed import as_completed
    from hrc_localizer.campaign.execute import dask_session
    with dask_session(workers) as client:
        futures = client.map(run_terms, runs, pure=False)
        run_of = {f.key: run for f, run in zip(futures, runs)}
        for fut in as_completed(futures):
            progress(label(run_of[fut.key]))
        return client.gather(futures)


def gather(runs, progress: Callable[[str], None] = lambda label: None,
           workers: int | None = None) -> tuple[Gathered, dict[str, str]]:
    """(per estimator, status and class the pooled Terms, {requested method: estimator name}) of `runs`;
    `progress` is called after each run; `workers`: run them on a Dask LocalCluster of that many processes."""
    parts: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    names: dict[str, str] = {}
    for run, (by_status, name) in zip(runs, _run_all(runs, progress, workers)):
        if names.setdefault(run.method, name) != name:
            raise ValueError(f"method {run.method} ran as {names[run.method]} and as {name}")
        for status, terms in by_status.items():
            parts[name][status][run.group].append(terms)
    pooled = {name: {st: {g: Terms(*(np.concatenate([getattr(t, f) for t in ts]) for f in Terms._fields))
                          for g, ts in groups.items()} for st, groups in by_status.items()}
              for name, by_status in parts.items()}
    return pooled, names


class MethodFit(NamedTuple):
    """The fits of one estimator: `ok` and `degraded` (None: no degraded tick; the ok fit serves)."""

    ok: Fit
    degraded: Fit | None

    def numbers(self) -> dict[str, float]:
        deg = self.degraded or self.ok
        return {"factor": self.ok.factor, "floor_m": round(self.ok.floor_m, 6),
                "degraded_factor": deg.factor, "degraded_floor_m": round(deg.floor_m, 6)}


def fit_method(by_status: dict[str, dict[str, Terms]], target: float, z_d_along: str = "largest_axis") -> MethodFit:
    """Both statuses' fits of one estimator's gathered terms (err and sigma in the sense `z_d_along`)."""
    k = _z_d_k(z_d_along)
    deg = {g: t for g, t in by_status.get("degraded", {}).items() if len(t.err_m)}
    return MethodFit(fit_calibration(by_status["ok"], k, target), fit_calibration(deg, k, target) if deg else None)


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def method_table(name: str, numbers: dict, provenance: dict, outside: dict[str, dict[str, float]],
                 section: str = "method") -> list[str]:
    """The `[SECTION."NAME"]` TOML lines (section "method" or "along_normal"): the model's numbers, the
    provenance, the fit's outside fractions."""
    lines = [f'[{section}."{name}"]'] + [f"{k} = {numbers[k]!r}" for k in NUMBERS]
    lines += [f"{k} = {_toml_value(v)}" for k, v in provenance.items()]
    for status in sorted(outside):
        lines.append(f'[{section}."{name}".fit_outside_fraction.{status}]')
        lines += [f'"{g}" = {round(f, 8)!r}' for g, f in sorted(outside[status].items())]
    return lines


HEADER = f"""# Calibrated uncertainty of each estimator (hrc_localizer.uncertainty, docs/localizer.md):
#     cov_calibrated = factor^2 cov + floor_m^2 I    (m^2; degraded_* while the hand is degraded),
# from which the monitor sizes Z_d. Written by `hrc-localizer calibrate-uncertainty` (each method's table
# says how it was made); change it by re-running that, not by hand.
format_version = {FORMAT_VERSION}
"""


def write_calibration(path: str | Path, tables: dict[tuple[str, str], list[str]]) -> Path:
    """Write `tables` ({(section, estimator name): its TOML lines}) into `path`, keeping the other tables of
    an existing file there; the largest axis' `[method]` tables first."""
    import tomllib
    path = Path(path)
    kept: dict[tuple[str, str], list[str]] = {}
    if path.exists():
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
        for section in SECTIONS.values():
            for name, table in doc.get(section, {}).items():
                if (section, name) not in tables:
                    prov = {k: v for k, v in table.items() if k not in NUMBERS and k != "fit_outside_fraction"}
                    kept[(section, name)] = method_table(name, table, prov, table.get("fit_outside_fraction", {}),
                                                         section)
    merged = {**kept, **tables}
    order = sorted(merged, key=lambda key: (key[0] != "method", key))
    path.write_text(HEADER + "\n" + "\n\n".join("\n".join(merged[key]) for key in order) + "\n", encoding="utf-8")
    return path


def calibrate(methods: Sequence[str], seeds: Sequence[int] = CALIBRATION_SEEDS, scenarios: Sequence[str] | None = None,
              target: float = FIT_TARGET, out: str | Path = SHIPPED_PATH, command: str = "",
              progress: bool = True, z_d_along: str = "largest_axis",
              duration_s: float | str = DURATION_S, workers: int | None = None) -> dict[str, MethodFit]:
    """Gather, fit and write (see module doc) for Z_d sized in the sense `z_d_along`, on runs of
    `duration_s` seconds (`OWN_DURATION`: each scenario's own length, the drill tasks whole); returns
    {estimator name: MethodFit}. `workers`: run on a Dask LocalCluster of that many processes (the
    campaign extra), else one by one here; the fit is the same either way."""
    from hrc_localizer.benchmark.progress import Progress
    from hrc_localizer.benchmark.safety_runs import SCENARIOS, VARIANTS, plan_runs
    scenarios = tuple(scenarios or SCENARIOS)
    runs = plan_runs(scenarios, seeds, methods, duration_s=None if duration_s == OWN_DURATION else float(duration_s),
                     z_d_along=z_d_along)
    with Progress(len(runs), "calibrate-uncertainty", enabled=progress) as bar:
        data, names = gather(runs, bar.update, workers)
    requested = {name: method for method, name in names.items()}
    fits, tables, section = {}, {}, SECTIONS[z_d_along]
    for name, by_status in data.items():
        fits[name] = fit = fit_method(by_status, target, z_d_along)
        ticks = {st: int(sum(len(t.err_m) for t in g.values())) for st, g in by_status.items()}
        outside = {"ok": fit.ok.outside_fraction, **({"degraded": fit.degraded.outside_fraction} if fit.degraded else {})}
        tables[(section, name)] = method_table(name, fit.numbers(), {
            "mean_zd_core_m": round(fit.ok.mean_zd_core_m, 6), "requested": requested[name], "seeds": list(seeds),
            "scenarios": list(scenarios), "variants": list(VARIANTS), "duration_s": duration_s,
            "target_outside_fraction": target, "z_d_along": z_d_along, "ticks": sum(ticks.values()),
            "degraded_ticks": ticks.get("degraded", 0), "command": command, "date": datetime.date.today().isoformat()},
            outside, section)
    write_calibration(out, tables)
    return fits
