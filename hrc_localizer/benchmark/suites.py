"""Benchmark suites: which scenarios are simulated and how (scenario, seed) units group into the runs
of the table.

- `drill-tasks`: task1..3; a run is one seed with its three tasks pooled, like the paper's Seq 1-3
  (each Seq was one experiment containing the three tasks).
- `arm-trajectories`: arm1..3; a run is one trajectory with its seeds pooled, like Sec. IV-B (each
  trajectory repeated three times).
"""
from __future__ import annotations

from dataclasses import dataclass

from hrc_localizer.errors import InputError


@dataclass(frozen=True)
class Suite:
    name: str
    scenarios: tuple[str, ...]
    group_by: str  # "seed" or "scenario"
    description: str


SUITES = {
    "drill-tasks": Suite("drill-tasks", ("task1", "task2", "task3"), "seed",
                         "worker drill tasks 1-3 in the furnished cell (paper Sec. IV-C, Table III)"),
    "arm-trajectories": Suite("arm-trajectories", ("arm1", "arm2", "arm3"), "scenario",
                              "tag on the Panda end effector, three trajectories (paper Sec. IV-B)"),
}


def get_suite(name: str) -> Suite:
    if name not in SUITES:
        raise InputError(f"unknown suite '{name}' (choose from {', '.join(SUITES)})")
    return SUITES[name]


def group_units(suite: Suite, seeds: list[int]) -> list[tuple[str, list[tuple[str, int]]]]:
    """[(run label, [(scenario, seed), ...]), ...] in table order."""
    if suite.group_by == "seed":
        return [(f"Seq {i + 1} (seed {s})", [(sc, s) for sc in suite.scenarios]) for i, s in enumerate(seeds)]
    return [(f"{sc} (seeds {','.join(map(str, seeds))})", [(sc, s) for s in seeds]) for sc in suite.scenarios]
