"""The closed-loop runs of the safety benchmark and of the uncertainty calibration: a scenario on a seed,
plain or with the campaign's draw, one method, through the headless runtime (the same loop, localizer,
monitor and simulated Panda as `run`).

- `plain`: the scenario file as it is (no scripted faults).
- `faults`: the campaign's randomised run of that seed (`scenarios.campaign.draw`: worker pose and
  timing, NLOS bursts, tag dropouts, an anchor failure, tag barometer drift, docs/simulator.md).

Every run lasts `DURATION_S` (the campaign's run length: three robot cycles; the drill tasks' first
20 s of 60) unless planned with another length (None: each scenario's own, the drill tasks whole).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

DURATION_S = 20.0
NEARFIELD = ("handover", "reach-in", "lunge", "occluded-approach", "dropout-near")
DRILL = ("task1", "task2", "task3")
SCENARIOS = DRILL + NEARFIELD
VARIANTS = ("plain", "faults")


@dataclass(frozen=True)
class SafetyRun:
    """One run: `method` as `--method` names it (`recommended` or an estimator); `duration_s` None: the
    scenario's own length; `z_d_along`: the monitor's `MonitorParams.z_d_along`."""

    scenario: str
    seed: int
    variant: str
    method: str
    duration_s: float | None = DURATION_S
    z_d_along: str = "largest_axis"

    @property
    def group(self) -> str:
        """The scenario class it counts in: the scenario, `+faults` for the campaign's draw."""
        return self.scenario if self.variant == "plain" else f"{self.scenario}+faults"

    def overrides(self) -> dict:
        if self.variant == "plain":
            return {}
        from scenarios.campaign import draw
        return dict(draw(self.scenario, self.seed, duration_s=self.duration_s))


def plan_runs(scenarios: Sequence[str], seeds: Sequence[int], methods: Sequence[str],
              variants: Sequence[str] = VARIANTS, duration_s: float | None = DURATION_S,
              z_d_along: str = "largest_axis") -> list[SafetyRun]:
    """Every (scenario, seed, variant, method), seeds innermost-but-one so that a partial run covers
    every scenario."""
    return [SafetyRun(sc, s, v, m, duration_s, z_d_along)
            for sc in scenarios for v in variants for s in seeds for m in methods]


def execute(run: SafetyRun, uncertainty: str | None = None, trace_out: list | None = None) -> dict:
    """The run's summary (`run --summary` keys) through the headless runtime; `uncertainty`: the
    calibration file (None: the shipped one, "none": uncalibrated). The loop trace goes to `trace_out`."""
    from hrc_localizer.runtime.headless import run_headless
    from hrc_localizer.runtime.inputs import RunOptions, inputs_for
    method = None if run.method == "recommended" else run.method
    inputs = inputs_for(RunOptions(scenario=run.scenario, seed=run.seed, method=method, duration_s=run.duration_s,
                                   overrides=run.overrides(), plot=False, uncertainty=uncertainty,
                                   z_d_along=run.z_d_along))
    return run_headless(inputs, trace_out)
