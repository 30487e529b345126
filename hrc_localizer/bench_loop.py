"""Timing of the real cell loop's ticks (a benchmark, never a test): `bench_stages(n)`.

Runs the simulated task2 scenario (seed 1) through `session.run` -- the very loop `run` uses, recording to
a temporary MCAP, display topics on -- for n localizer ticks (n x 50 ms of loop time) and returns the
wall durations in ns of every whole tick:

    tick_localizer   one 20 Hz tick, in the localizer process: poll devices, parse, watchdog, front end,
                     estimator (the recommended one), its messages encoded (raw bytes, sensors,
                     estimate; the status stays a dict for the loop's deadline counts); the loop then
                     hands them to the recorder (~50 us, not included)
    tick_monitor     one 1 kHz tick: read the robot state, SafetyMonitor.tick, program step, command, the
                     three records handed to the recorder (the writer process formats their JSON)
    scene            one Foxglove scene + transforms publish (every 100 ms, in its own slot)

`python -m hrc_localizer.bench_loop [n]` prints median / p99 / max in microseconds.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path


def bench_stages(n: int = 400, scenario: str = "task2", method: str | None = None) -> dict[str, list[int]]:
    from hrc_localizer.runtime.session import RunOptions, run

    with tempfile.TemporaryDirectory() as d:
        traces: list = []
        opts = RunOptions(scenario=scenario, seed=1, method=method, duration_s=max(1, n) * 0.05 + 0.01,
                          out=str(Path(d) / "bench.mcap"), plot=False)
        run(opts, note=lambda *_: None, trace_out=traces, summarize_run=False)
    tr = traces[0]
    return {"tick_localizer": list(tr.localizer_tick_ns[:n]), "tick_monitor": list(tr.monitor_tick_ns),
            "scene": list(tr.scene_ns)}


def runtime_stages(n: int = 400) -> dict[str, list[int]]:
    """For `hrc-localizer bench`: the loop's 1 kHz tick is reported as `tick_monitor_loop`, since
    `tick_monitor` is robot_bridge's (monitor + trajectory step without logging, the issue-5 target)."""
    stages = bench_stages(n)
    stages["tick_monitor_loop"] = stages.pop("tick_monitor")
    return stages


def main(argv: list[str] | None = None) -> int:
    import numpy as np
    argv = sys.argv[1:] if argv is None else argv
    n = int(argv[0]) if argv else 400
    for stage, v in bench_stages(n).items():
        a = np.asarray(v) / 1e3
        print(f"{stage:16s} n={len(a):6d}  median {np.median(a):8.1f} us  p99 {np.percentile(a, 99):8.1f} us  max {a.max():8.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
