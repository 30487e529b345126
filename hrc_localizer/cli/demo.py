"""`demo`: every method on a real recording (the UTIL log in ../shared when present) or on the embedded
default scenario, as one table."""
from __future__ import annotations

from pathlib import Path

from firmware_io.records import TruthSample
from hrc_localizer.calibrate import calibrate, calibrated_cell
from hrc_localizer.cell import load_cell
from hrc_localizer.cli._common import note
from hrc_localizer.estimators import ESTIMATORS
from hrc_localizer.methods import make_estimator, recommended_estimator
from hrc_localizer.evaluate import Track, metrics
from hrc_localizer.frontend import FrontendParams
from hrc_localizer.height import HeightParams
from hrc_localizer.pipeline import localize
from hrc_localizer.sensor_log import read_sensor_log, write_sensor_log

COMMAND = "demo"
HELP = "run every estimator on the real UTIL recording (when ../shared is present) or the default scenario; print a table"

UTIL_DIR = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets" / "util-twr-obs-log1"


def add_arguments(p) -> None:
    p.add_argument("--dataset", default=str(UTIL_DIR), help="directory with log.csv and cell-*.toml (default: the shared UTIL log)")
    p.add_argument("--out", default="out/demo", help="directory for estimate CSVs (default out/demo)")


def _default_scenario(out: Path) -> list[tuple[str, Path, Path]]:
    """Simulate task2 of the paper cell (seed 1) into out/ and return it as a (name, log, cell) entry."""
    import scenarios
    from hrc_localizer.scenario_bridge import to_cell_spec
    cell = load_cell(scenarios.default_cell_path())
    run = scenarios.simulate("task2", 1, to_cell_spec(cell))
    log = out / "task2-seed1.csv"
    write_sensor_log(log, run.records, anchor_ids=cell.anchor_ids, comments=["simulated task2, seed 1"])
    return [("sim task2 (paper cell)", log, Path(scenarios.default_cell_path()))]


def _row(name, m) -> str:
    return (f"| {name:22s} | {m['rmse_3d_m']:.3f} | {m['rmse_x_m']:.3f} | {m['rmse_y_m']:.3f} | {m['rmse_z_m']:.3f} "
            f"| {m['p95_m']:.3f} | {100 * m['frac_over_0_3m']:5.1f} | {m['coverage_95']:.2f} |")


def run(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    dataset = Path(args.dataset)
    if (dataset / "log.csv").is_file():
        entries = [(f"{dataset.name} {c.stem}", dataset / "log.csv", c) for c in sorted(dataset.glob("cell-*.toml"))]
        note(f"real recording: {dataset} (per-anchor offsets calibrated on the same log)")
    else:
        note(f"{dataset} not found: using the embedded default scenario")
        entries = _default_scenario(out)
    for name, log_path, cell_path in entries:
        cell = load_cell(cell_path)
        log = read_sensor_log(log_path, cell)
        if len(log.truth()[0]) and not any(a.range_offset_sd_m is not None for a in cell.anchors):
            cals = calibrate(log, cell)
            cell = calibrated_cell(cell, cals)
        truth_t, truth_p = log.truth()
        records = [r for r in log.records if not isinstance(r, TruthSample)]
        print(f"\n{name}: {len(records)} sensor records, anchors {', '.join(log.anchor_ids)}")
        print("| method                 | 3D RMSE | x | y | z | P95 | >0.3 m % | cov95 |")
        print("|---|---|---|---|---|---|---|---|")
        plain = localize(records, cell, make_estimator("wls", cell),
                         frontend_params=FrontendParams(height=HeightParams(dynamic=False)))
        print(_row("plain reference", metrics(Track.from_estimates(plain), truth_t, truth_p)))
        for method in ESTIMATORS:
            est = localize(records, cell, make_estimator(method, cell))
            print(_row(method, metrics(Track.from_estimates(est), truth_t, truth_p)))
        rec, choice = recommended_estimator(cell)
        if rec.method not in ESTIMATORS:
            est = localize(records, cell, rec)
            print(_row("recommended", metrics(Track.from_estimates(est), truth_t, truth_p)))
        print(f"recommended = {choice}")
        print("plain reference = per-epoch 2-D Gauss-Newton at a fixed-weight (0.05) EMA barometric height")
    return 0
