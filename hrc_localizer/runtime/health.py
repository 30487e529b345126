"""Sensor health over a run, from the watchdog's state per stream at every localizer tick: what fraction of
ticks each stream was healthy, and warnings a user must not miss (a device that never delivered, or went
stale and stayed so). `run` prints the warnings while it runs and puts them in the summary."""
from __future__ import annotations

from collections import Counter
from typing import Sequence

UNAVAILABLE = ("stale", "disconnected")


def sensor_health(sensor_states: Sequence[dict]) -> dict[str, dict[str, float]]:
    """Per stream: the fraction of localizer ticks in each watchdog state."""
    counts: dict[str, Counter] = {}
    for tick in sensor_states:
        for stream, state in tick.items():
            counts.setdefault(stream, Counter())[state] += 1
    return {s: {k: v / sum(c.values()) for k, v in sorted(c.items())} for s, c in sorted(counts.items())}


def health_warnings(sensor_states: Sequence[dict]) -> list[str]:
    """One line per stream that never delivered (never left stale/disconnected) or ended unavailable."""
    out = []
    streams = sorted({s for tick in sensor_states for s in tick})
    for stream in streams:
        states = [tick.get(stream) for tick in sensor_states]
        if all(st in UNAVAILABLE for st in states):
            out.append(f"{stream}: never delivered ({states[-1]} for the whole run)")
            continue
        tail = 0
        for st in reversed(states):
            if st not in UNAVAILABLE:
                break
            tail += 1
        if tail:
            out.append(f"{stream}: {states[-1]} for the last {tail} localizer ticks of the run")
    return out
