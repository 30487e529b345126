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

STALL_MS = (2, 3, 4, 6, 8, 12, 19, 27, 45, 80, 130)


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
    for r in range(args.runs):
        scenario = rng.choice(args.scenarios.split(","))
        stalls.clear()
        stalls.update({rng.randrange(1000, 11000) * 1_000_000: rng.choice(STALL_MS) * 1_000_000 + rng.randrange(1_000_000)
                       for _ in range(args.stalls)})
        try:
            s, _ = run(RunOptions(scenario=scenario, seed=rng.randrange(1, 5), duration_s=12, out="/tmp/stall_sweep.mcap",
                                  plot=False), note=lambda *_: None)
            print(f"{r} {scenario}: robot faults {s['robot_faults']}, moving {s['moving_fraction']:.3f}, "
                  f"misses {s['deadline_misses_by_loop']}", flush=True)
        except RobotFault as exc:
            faulted += 1
            print(f"{r} {scenario}: FAULT {exc} (stalls {sorted(stalls.items())})", flush=True)
    print(f"{faulted} of {args.runs} runs faulted")
    return 1 if faulted else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
