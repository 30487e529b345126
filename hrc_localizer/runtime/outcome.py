"""A finished run's summary: `summary.summarize` (safety against the truth, productivity, timing) plus the
Z_d coverage against the truth and the sensors' health, with the run's spec as provenance. Shared by
recorded and headless runs, so both report the same numbers."""
from __future__ import annotations

from hrc_localizer.runtime.coverage import zd_coverage
from hrc_localizer.runtime.health import health_warnings, sensor_health
from hrc_localizer.runtime.spec import RunSpec


def run_summary(spec: RunSpec, trace, parts, robot, extra: dict | None = None) -> dict:
    """The summary dict of one run: `parts` are the monitor side's (`compose.MonitorParts`), `robot` the
    robot port (its refused commands count as faults), `extra` keys added to the run's description."""
    from hrc_localizer.runtime.programs import nominal_cycle_s
    from hrc_localizer.runtime.summary import summarize
    nominal = nominal_cycle_s(parts.panda, spec.program.cycle_rad) if spec.apply_scale else None
    meta = {"scenario": spec.scenario, "seed": spec.seed, "method": spec.estimator.method,
            "estimator": spec.estimator.description, "mode": spec.mode,
            "robot_limit_fraction": spec.robot_limit_fraction, **(extra or {})}
    summary = summarize(trace, panda=parts.panda, monitor=parts.stage.monitor, program=parts.program,
                        nominal_cycle_s=nominal, scripted=not spec.apply_scale, meta=meta,
                        robot_faults=len(robot.faults))
    summary.update(zd_coverage(trace))
    summary["sensor_health"] = sensor_health(trace.sensor_states)
    summary["warnings"] = health_warnings(trace.sensor_states)
    return summary
