#!/usr/bin/env python3
"""Random loop stalls against the simulated Panda: does any stall make it refuse a command?

    python scripts/stall_sweep.py [--runs 30] [--seed 7] [--scenarios task1,task3] [--stalls 12]

Each run is a simulated scenario (12 s, a random seed 1-4) whose pacer wakes late at `--stalls` random
deadlines by 2-130 ms (the realtime loop's skip-and-count path, deterministic). Prints one line per run
(robot faults, moving fraction, deadline misses) or the `RobotFault` with the stalls that caused it; exits
1 when any run faulted.
"""
from __future__ import annotations

import argparse
import random
import sys
import tempfile
from pathlib import Path

STALL_MS = (2, 3, 4, 6, 8, 12, 19, 27, 45, 80, 130)
MS = 1_000_000


def main(argv: list[str]) -> int:
    import hrc_localizer.runtime.timing as timing
    from hrc_localizer.runtime.session import RunOptions, run
    from robot_bridge.errors import RobotFault

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--scenarios", default="task1,task3")
    ap.add_argument("--stalls", type=int, default=12)
    args = ap.parse_args(argv)

    stalls: dict[int, int] = {}
    wake = timing.SimulatedPacer.wait_until

    def stalling(self, deadline_ns):
        wake(self, deadline_ns)
        if deadline_ns in stalls:
            self.clock.advance_ns(stalls[deadline_ns])

    timing.SimulatedPacer.wait_until = stalling
    timing.SimulatedPacer.lands_on_deadlines = False  # the localizer process must not compute ahead
    rng = random.Random(args.seed)
    faulted = 0
    tmp = tempfile.mkdtemp(prefix="stall_sweep-")
    for r in range(args.runs):
        scenario = rng.choice(args.scenarios.split(","))
        stalls.clear()
        for _ in range(args.stalls):
            stalls[rng.randrange(1000, 11000) * MS] = rng.choice(STALL_MS) * MS + rng.randrange(MS)
        try:
            s, _ = run(RunOptions(scenario=scenario, seed=rng.randrange(1, 5), duration_s=12, plot=False,
                                  out=str(Path(tmp) / "run.mcap")), note=lambda *_: None)
            print(f"{r} {scenario}: robot faults {s['robot_faults']}, moving {s['moving_fraction']:.3f}, "
                  f"misses {s['deadline_misses_by_loop']}", flush=True)
        except RobotFault as exc:
            faulted += 1
            print(f"{r} {scenario}: FAULT {exc} (stalls {sorted(stalls.items())})", flush=True)
    print(f"{faulted} of {args.runs} runs faulted")
    return 1 if faulted else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
