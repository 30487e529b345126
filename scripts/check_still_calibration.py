#!/usr/bin/env python3
"""The still-point calibration checked against motion capture (the numbers in docs/calibration.md).

    python scripts/check_still_calibration.py [--seeds 20] [--skip-real] [--skip-sim]

1. Real logs in ../shared/datasets (skipped when absent): still windows cut from the truth, offsets from them
   against the offsets from the whole flight, and the robust-ekf locate error with each calibration.
2. Simulated sessions (the simulator's true offsets): offset error against the number of points and the
   seconds per point, with the tag hand-held (the body beside it) and on a stand.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from hrc_localizer.cell import load_cell
from hrc_localizer.errors import InputError
from hrc_localizer.sensor_log import read_sensor_log
from hrc_localizer.still_points_check import offset_errors, real_log_check, simulated_session

DATASETS = Path(__file__).resolve().parents[1] / ".." / "shared" / "datasets"
REAL_LOGS = [("util-twr-obs-log1", "log.csv", "cell-8.toml"), ("rcv-uwb", "seq1/log.csv", "seq1/cell.toml")]
POINTS = (2, 4, 8, 16)
HOLDS_S = (3.0, 5.0, 10.0)


def real(dataset: Path) -> None:
    for name, log_name, cell_name in REAL_LOGS:
        if not (dataset / name / log_name).exists():
            print(f"{name}: not found under {dataset.resolve()}, skipped")
            continue
        cell = load_cell(dataset / name / cell_name)
        log = read_sensor_log(dataset / name / log_name, cell)
        check = real_log_check(log, cell)
        print(f"\n### {name} {log_name} with {cell_name}\n")
        for r in check.refusals:
            print(f"- refused: {r}")
        print(f"- holds used (shortened by {check.margin_s:.1f} s at both ends): " + "; ".join(
            f"{w.point.name()} at ({w.point.p_m[0]:.3f}, {w.point.p_m[1]:.3f}, {w.point.p_m[2]:.3f}), "
            f"{w.n_ranges} ranges" for w in check.windows))
        holds = " | ".join(f"hold {k + 1}" for k in range(len(check.windows)))
        print(f"\n| anchor | mocap offset | still offset (sd) | difference | {holds} | mocap noise | still noise |")
        print("|---" * (6 + len(check.windows)) + "|")
        for m, s in zip(check.mocap, check.still):
            per_hold = " | ".join(f"{w.offsets_m[m.anchor_id]:+.3f}" if m.anchor_id in w.offsets_m else "-"
                                  for w in check.windows)
            print(f"| {m.anchor_id} | {m.offset_m:+.3f} | {s.offset_m:+.3f} ({s.offset_sd_m:.3f}) | "
                  f"{s.offset_m - m.offset_m:+.3f} | {per_hold} | {m.range_sd_m:.3f} | {s.range_sd_m:.3f} |")
        print("\n| robust-ekf over the whole log | 3D RMSE | P95 | cov95 | ok % |\n|---|---|---|---|---|")
        for label, m in (("mocap calibration", check.locate_mocap), ("still-point calibration", check.locate_still),
                         ("no calibration (offsets 0)", check.locate_uncalibrated)):
            print(f"| {label} | {m['rmse_3d_m']:.3f} | {m['p95_m']:.3f} | {m['coverage_95']:.2f} | "
                  f"{100 * m['status_fraction'].get('ok', 0.0):.1f} |")


def simulated(seeds: int) -> None:
    print(f"\n### Simulated sessions ({seeds} seeds per row; paper cell, 4 anchors)\n")
    print("| tag | points | s per point | offset error RMS | P95 abs | claimed sd (mean) | within 2 sd | holds dropped |")
    print("|---|---|---|---|---|---|---|---|")
    for on_stand in (False, True):
        for n in POINTS:
            for hold in HOLDS_S:
                errs, sds, dropped, failed = [], [], 0, 0
                for seed in range(1, seeds + 1):
                    try:
                        e, s, d = offset_errors(simulated_session(n, hold, seed, on_stand))
                    except InputError:
                        failed += 1
                        continue
                    errs.append(e)
                    sds.append(s)
                    dropped += d
                e, s = np.concatenate(errs), np.concatenate(sds)
                tag = "on a stand" if on_stand else "hand-held"
                print(f"| {tag} | {n} | {hold:.0f} | {np.sqrt(np.mean(e ** 2)):.3f} | {np.percentile(np.abs(e), 95):.3f} | "
                      f"{s.mean():.3f} | {np.mean(np.abs(e) <= 2 * s):.2f} | {dropped}"
                      + (f" ({failed} sessions refused)" if failed else "") + " |")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20, help="simulated sessions per row (default 20)")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-sim", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if not args.skip_real:
        real(DATASETS)
    if not args.skip_sim:
        simulated(args.seeds)
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
