"""The scenario regression suite's runs and their exact comparison (shared by the test and by the writer).

    python -m tests.runtime.scenario_runs --write    # regenerate tests/data/runtime_baselines.json

Regenerate only for a deliberate behaviour change, and name it (and the numbers that moved) in the commit
message; a baseline rewritten to make a test pass hides the change the test exists to catch.

Every case is a simulated `run` (seed 1, recorded, no plot): the drill tasks and arm scenarios for their
first 8 s, the near-field scenarios for 12 s with their event in the first robot cycle
(`approach__cycle = 0`; in the scenario files it is in the second, ~7 s later) so that the approach, the
stop, the resume and the end of the disturbed cycle (`task_time_ratio`) fit in a short run.

Simulated runs are deterministic (no wall clock, seeded noise, the localizer's schedule known in advance),
so the summary must come out the same in any process: integers, strings, booleans and nulls exactly;
floats within `FLOAT_REL` relative (summation order may differ where numpy vectorises); downstream of a
learned model (ONNX Runtime is not bit-exact across builds) within the estimator's stated tolerance
(`EstimatorSpec.tolerance_m`, 1e-5, as `replay --check` uses). The baseline file records the library
versions it was made with, so a failure on a learned case can be told apart from a different build.
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrc_localizer.runtime.session import RunOptions, run

BASELINES = Path(__file__).resolve().parents[1] / "data" / "runtime_baselines.json"
SEED = 1
FLOAT_REL = 1e-9   # floats of deterministic stages: only the summation order may differ
FLOAT_ABS = 1e-12  # ... and a value that is 0 up to rounding (m or a fraction: far below any resolution)
DRILL_S = 8.0
NEARFIELD_S = 12.0
FIRST_CYCLE = {"approach__cycle": 0}
KEYS = ("method", "violations", "contacts", "min_separation_m", "min_margin_m", "scaled_fraction",
        "stopped_fraction", "stops", "stops_by_reason", "nuisance_stops", "cycles_completed", "task_time_ratio",
        "zd_outside_fraction", "zd_ticks", "estimate_rmse_m", "deadline_misses", "robot_faults")
LIBRARIES = ("numpy", "onnxruntime", "pin", "ruckig")


@dataclass(frozen=True)
class Case:
    """One baseline run: scenario, estimator (None: the recommended one), loop time, simulator overrides."""

    scenario: str
    method: str | None
    duration_s: float
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.scenario}-{self.method or 'recommended'}"

    def definition(self) -> dict[str, Any]:
        """What the baseline file stores about the run (a case changed without regenerating is caught)."""
        return {"scenario": self.scenario, "method": self.method, "seed": SEED, "duration_s": self.duration_s,
                "overrides": dict(self.overrides)}


CASES = [Case(s, None, DRILL_S) for s in ("task1", "task2", "task3", "arm1", "arm2", "arm3")]
CASES += [Case("task1", "wls", DRILL_S)]
CASES += [Case(s, None, NEARFIELD_S, FIRST_CYCLE)
          for s in ("handover", "reach-in", "lunge", "occluded-approach", "dropout-near")]
CASES += [Case("lunge", "wls", NEARFIELD_S, FIRST_CYCLE)]


def run_case(case: Case, directory: Path) -> dict:
    """The baseline keys of the case's run summary."""
    summary, _ = run(RunOptions(scenario=case.scenario, seed=SEED, method=case.method, duration_s=case.duration_s,
                                out=str(directory / f"{case.id}.mcap"), plot=False, overrides=dict(case.overrides)),
                     note=lambda *_: None)
    return {k: summary.get(k) for k in KEYS}


def libraries() -> dict[str, str]:
    """Versions of the libraries whose arithmetic the runs depend on ("" when one is not installed)."""
    from hrc_localizer.runtime.provenance import installed_version
    return {name: installed_version(name) for name in LIBRARIES}


def differences(got: Any, ref: Any, float_tol: float, path: str = "") -> list[str]:
    """Where `got` differs from the baseline `ref` (see module doc: exact, floats within `float_tol`
    relative and `FLOAT_ABS`); empty when they agree."""
    if isinstance(got, dict) and isinstance(ref, dict):
        if got.keys() != ref.keys():
            return [f"{path or 'summary'}: keys {sorted(got)} != baseline {sorted(ref)}"]
        return [d for k in sorted(ref) for d in differences(got[k], ref[k], float_tol, f"{path}.{k}" if path else k)]
    if isinstance(got, float) and isinstance(ref, float):
        if math.isclose(got, ref, rel_tol=float_tol, abs_tol=FLOAT_ABS):
            return []
        return [f"{path}: {got!r} != baseline {ref!r} (relative {abs(got - ref) / max(abs(ref), FLOAT_ABS):.2e}, "
                f"allowed {float_tol:g})"]
    if type(got) is not type(ref) or got != ref:
        return [f"{path}: {got!r} != baseline {ref!r}"]
    return []


def float_tolerance(case: Case) -> float:
    """The relative tolerance of the case's floats: `FLOAT_REL`, or the stated tolerance of its estimator's
    learned stage (the scenarios run in the default cell)."""
    import scenarios
    from hrc_localizer import methods
    from hrc_localizer.cell import load_cell
    return max(FLOAT_REL, methods.resolve(case.method, load_cell(scenarios.default_cell_path())).tolerance_m)


def main(argv: list[str]) -> int:
    if argv != ["--write"]:
        print(__doc__)
        return 2
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for case in CASES:
            out[case.id] = {"case": case.definition(), "summary": run_case(case, Path(d))}
            print(case.id, out[case.id]["summary"])
    BASELINES.write_text(json.dumps({"libraries": libraries(), "cases": out}, indent=1, sort_keys=True) + "\n")
    print(f"wrote {BASELINES}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
