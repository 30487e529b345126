"""Does a campaign speak for this code? Stored runs made again here, every deterministic field compared.

A campaign of thousands of runs takes hours; the code moves on meanwhile. Its results speak for a later
build only if that build makes the same runs the same way. `verify` re-makes the runs most likely to show a
difference: the smallest true margins to S_p (where the monitor's decisions matter most) and the runs with
the most injected faults (NLOS bursts, anchor outages, radio silences: where the integrity checks and the
estimator's fallbacks act), one by one in this process, and compares each result row with the stored one
(every key but the timings).
"""
from __future__ import annotations

import json
from typing import Callable, Sequence

from hrc_localizer.campaign.plan import RunTask
from hrc_localizer.campaign.worker import TIMING_KEYS, execute


def _faults(row: dict) -> int:
    """Injected events of a run: the list-valued overrides (bursts, outages, silences)."""
    return sum(len(v) for v in (row.get("overrides") or {}).values() if isinstance(v, list))


def _margin(row: dict) -> float:
    m = row.get("min_margin_m")
    return float("inf") if m is None else m


def pick(rows: Sequence[dict], k: int) -> list[dict]:
    """k stored rows: half (rounded up) with the smallest margins, the rest with the most faults."""
    by_margin = sorted(rows, key=lambda r: (_margin(r), r["run_id"]))[: (k + 1) // 2]
    chosen = {r["run_id"] for r in by_margin}
    by_faults = [r for r in sorted(rows, key=lambda r: (-_faults(r), _margin(r), r["run_id"])) if r["run_id"] not in chosen]
    return by_margin + by_faults[: k - len(by_margin)]


def _comparable(row: dict) -> dict:
    """The row as the store keeps it (JSON, sorted keys), without the timings."""
    return {k: v for k, v in json.loads(json.dumps(row, sort_keys=True)).items() if k not in TIMING_KEYS}


def verify(rows: Sequence[dict], tasks: Sequence[RunTask], k: int,
           progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """Re-make `k` of the stored `rows` (`pick`) from their planned `tasks`; per run {"run_id", "margin_m",
    "faults", "identical", "differences": {key: [stored, now]}, "new_fields"}. Every field the stored row has
    must come out the same (one the re-made run lacks is a difference); a field of this build that the
    stored row predates (a key added to `worker.RESULT_KEYS` since) is listed in "new_fields", not judged:
    the stored run says nothing about it."""
    task_of = {t.run_id: t for t in tasks}
    chosen = [r for r in pick(rows, k) if r["run_id"] in task_of]
    out = []
    for i, stored in enumerate(chosen, 1):
        old, new = _comparable(stored), _comparable(execute(task_of[stored["run_id"]]))
        diff = {key: [old[key], new.get(key)] for key in sorted(old) if key not in new or old[key] != new[key]}
        out.append({"run_id": stored["run_id"], "margin_m": stored.get("min_margin_m"), "faults": _faults(stored),
                    "identical": not diff, "differences": diff, "new_fields": sorted(new.keys() - old.keys())})
        if progress is not None:
            progress(i, len(chosen))
    return out
