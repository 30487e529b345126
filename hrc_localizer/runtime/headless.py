"""A headless run: the same loop, stages, monitor, program and robot as `run`, with no recording and the
localizer in the loop's thread (no helper processes), for Monte-Carlo campaigns where thousands of runs
need only their summaries. `run` with a recording remains the way to look at one run (a campaign re-runs
its worst runs that way).
"""
from __future__ import annotations

from hrc_localizer.runtime.inputs import RunInputs


class _NoRecording:
    """The recorder's interface, keeping nothing."""

    def write(self, topic, log_time_ns, publish_time_ns, msg) -> None:
        pass

    def tick(self, t_ns: int) -> None:
        pass


def run_headless(inputs: RunInputs, trace_out: list | None = None) -> dict:
    """Run `inputs` (a simulated or log-driven run) as fast as possible; returns its summary (and appends
    the loop trace to `trace_out`)."""
    from firmware_io.clock import ManualClock
    from hrc_localizer.runtime import compose
    from hrc_localizer.runtime.localizer_process import InlineLocalizer
    from hrc_localizer.runtime.loop import CellLoop
    from hrc_localizer.runtime.outcome import run_summary
    from hrc_localizer.runtime.timing import SimulatedPacer

    spec = inputs.spec
    if spec.mode != "simulated":
        raise ValueError(f"a headless run is simulated; this spec is {spec.mode!r}")
    nothing = _NoRecording()
    parts = compose.build_monitor(spec, nothing.write)
    localizer = InlineLocalizer(inputs.devices, lambda emit: compose.build_localizer(spec, emit), record=False)
    clock = ManualClock(0)
    robot = compose.build_robot(spec, parts, clock, inputs.joints)
    loop = CellLoop(clock=clock, pacer=SimulatedPacer(clock), localizer=localizer, monitor=parts.stage,
                    robot=robot, recorder=nothing, params=spec.runtime, duration_ns=inputs.duration_ns)
    localizer.start(0)
    try:
        trace = loop.run()
    finally:
        localizer.close()
    if trace_out is not None:
        trace_out.append(trace)
    return run_summary(spec, trace, parts, robot, {"recording": None, "headless": True})
