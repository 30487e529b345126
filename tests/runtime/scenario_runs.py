"""The scenario regression suite's runs (shared by the test and by the baseline writer).

    /work/venv/bin/python -m tests.runtime.scenario_runs --write    # refresh tests/data/runtime_baselines.json
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from hrc_localizer.runtime.session import RunOptions, run

BASELINES = Path(__file__).resolve().parents[1] / "data" / "runtime_baselines.json"
DURATION_S = 8.0
CASES = [("task1", None), ("task2", None), ("task3", None), ("arm1", None), ("arm2", None), ("arm3", None),
         ("task1", "wls")]
KEYS = ("violations", "min_separation_m", "scaled_fraction", "stopped_fraction", "cycles_completed",
        "estimate_rmse_m", "deadline_misses", "robot_faults", "method")


def case_id(scenario: str, method: str | None) -> str:
    return f"{scenario}-{method or 'recommended'}"


def run_case(scenario: str, method: str | None, directory: Path) -> dict:
    summary, _ = run(RunOptions(scenario=scenario, seed=1, method=method, duration_s=DURATION_S,
                                out=str(directory / f"{case_id(scenario, method)}.mcap"), plot=False),
                     note=lambda *_: None)
    return {k: summary.get(k) for k in KEYS}


def main(argv: list[str]) -> int:
    if "--write" not in argv:
        print(__doc__)
        return 2
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for scn, method in CASES:
            out[case_id(scn, method)] = run_case(scn, method, Path(d))
            print(case_id(scn, method), out[case_id(scn, method)])
    BASELINES.write_text(json.dumps({"duration_s": DURATION_S, "seed": 1, "cases": out}, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
