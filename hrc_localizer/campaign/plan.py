"""Which runs a campaign makes. A run is (scenario, run index, method); its world (worker start pose and
timing, approach speed and direction, NLOS bursts, dropouts, anchor failures, barometer drift: whatever the
scenario's distributions draw, `scenarios.campaign`) depends on (campaign seed, scenario, run index) only,
so every method meets the same worlds (a paired comparison) and any single run can be made again exactly
from its `RunTask`.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np


@dataclass(frozen=True)
class RunTask:
    """One run: `run_seed` seeds the simulator; `overrides` are the drawn simulator parameters."""

    scenario: str
    index: int
    method: str
    run_seed: int
    overrides: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    duration_s: float | None = None
    monitor_parts: str = "closest"  # MonitorParams.parts of the run's safety monitor
    z_d_along: str = "largest_axis"  # MonitorParams.z_d_along of the run's safety monitor

    @property
    def run_id(self) -> str:
        return f"{self.scenario}/{self.method}/{self.index:06d}"


def run_seed(campaign_seed: int, scenario: str, index: int) -> int:
    """The simulator seed of run `index` of `scenario` (independent streams per scenario and run)."""
    ss = np.random.SeedSequence([int(campaign_seed), zlib.crc32(scenario.encode()), int(index)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def draw_overrides(scenario: str, seed: int, duration_s: float | None = None) -> dict[str, Any]:
    """The scenario's randomised parameters for a run seed (`scenarios.campaign.draw`: a run's events fit
    into `duration_s`); {} for a scenario whose file draws none."""
    from scenarios.campaign import draw
    return dict(draw(scenario, seed, duration_s=duration_s))


def plan(scenarios: Sequence[str], runs: int, campaign_seed: int, methods: Sequence[str],
         duration_s: float | None = None, monitor_parts: str = "closest",
         z_d_along: str = "largest_axis") -> list[RunTask]:
    """runs x scenarios x methods tasks, interleaved so that a partial campaign covers every scenario and
    method evenly."""
    tasks = []
    for i in range(runs):
        for name in scenarios:
            seed = run_seed(campaign_seed, name, i)
            overrides = draw_overrides(name, seed, duration_s)
            tasks += [RunTask(name, i, m, seed, overrides, duration_s, monitor_parts, z_d_along) for m in methods]
    return tasks
