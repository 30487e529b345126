"""Randomised runs for a Monte-Carlo safety campaign: one run of a scenario with its parameters drawn from the
documented distributions of scenarios/data/campaign.toml, seeded per run so (scenario, run_seed) re-makes it
exactly.

    overrides = scenarios.campaign.draw("handover", 17)
    # {"approach__phase_s": 4.43, ..., "uwb__nlos_bursts": [...], "radio__silent": [...], ...}
    run = scenarios.simulate("handover", 17, cell, **overrides)

`draw` is pure (no global state; the data files are only read), cheap (about 5 ms, TOML parsing) and needs no
cell: a fault names its anchor by an index that the simulator takes modulo the cell's number of anchors. The
run's simulator noise uses the same run_seed through `simulate`'s own streams; the draw has a stream of its
own, so a change to a distribution does not change the sensor noise of a run, and vice versa.
"""
from __future__ import annotations

import functools
import zlib
from typing import Any, Mapping, Sequence

import numpy as np

from scenarios import config

DRAW_STREAM = zlib.crc32(b"scenarios.campaign")  # third entropy word: keeps the draw apart from simulate()'s streams
NEARFIELD_TABLE = "nearfield"
# A fault's anchor is drawn as an integer in [0, ANCHOR_SLOTS) and taken modulo the cell's number of anchors:
# 840 is divisible by 1..8, so the choice is uniform for any cell of up to 8 anchors.
ANCHOR_SLOTS = 840
_TRUNCATION_TRIES = 1000


def sample(rng: np.random.Generator, spec: Mapping[str, Any], key: str = "parameter"):
    """One value of a distribution spec ({uniform: [lo, hi]}, {normal: [mean, sd], within: [lo, hi]},
    {choice: [...]}); ValueError naming `key` for anything else."""
    if "uniform" in spec:
        lo, hi = (float(v) for v in spec["uniform"])
        if not hi >= lo:
            raise ValueError(f"{key}: uniform needs low <= high, got {spec['uniform']!r}")
        return float(rng.uniform(lo, hi))
    if "normal" in spec:
        mean, sd = (float(v) for v in spec["normal"])
        lo, hi = (float(v) for v in spec.get("within", (-np.inf, np.inf)))
        if not (sd >= 0 and lo <= mean <= hi):
            raise ValueError(f"{key}: normal needs sd >= 0 and the mean within its bounds, got {dict(spec)!r}")
        for _ in range(_TRUNCATION_TRIES):
            v = float(rng.normal(mean, sd))
            if lo <= v <= hi:
                return v
        raise ValueError(f"{key}: the bounds {spec['within']!r} keep almost nothing of normal{spec['normal']!r}")
    if "choice" in spec:
        values = list(spec["choice"])
        if not values:
            raise ValueError(f"{key}: choice needs at least one value")
        return values[int(rng.integers(len(values)))]
    raise ValueError(f"{key}: a distribution is {{uniform = [lo, hi]}}, {{normal = [mean, sd], within = [lo, hi]}} "
                     f"or {{choice = [...]}}, got {dict(spec)!r}")


def _windows(rng: np.random.Generator, rate_per_min: float, length_s: Sequence[float], duration_s: float):
    """(start_s, duration_s) pairs: Poisson starts (uniform over the run), uniform lengths."""
    n = int(rng.poisson(float(rate_per_min) * duration_s / 60.0))
    starts = np.sort(rng.uniform(0.0, duration_s, n))
    lengths = rng.uniform(float(length_s[0]), float(length_s[1]), n)
    return [(round(float(s), 4), round(float(d), 4)) for s, d in zip(starts, lengths)]


def draw_faults(rng: np.random.Generator, faults: Mapping[str, Any], duration_s: float) -> dict[str, Any]:
    """The scripted faults of one run as overrides: NLOS bursts, tag dropouts, an anchor failure, tag
    barometer drift ([faults] of campaign.toml). Anchors are indices (see ANCHOR_SLOTS)."""
    b = faults["nlos_bursts"]
    bursts = [{"anchor": int(rng.integers(ANCHOR_SLOTS)), "start_s": s, "duration_s": d,
               "material": str(b["materials"][int(rng.integers(len(b["materials"])))])}
              for s, d in _windows(rng, b["rate_per_min"], b["duration_s"], duration_s)]
    t = faults["tag_dropouts"]
    silent = [{"start_s": s, "duration_s": d} for s, d in _windows(rng, t["rate_per_min"], t["duration_s"], duration_s)]
    a = faults["anchor_failure"]
    fails, anchor = rng.random() < float(a["probability"]), int(rng.integers(ANCHOR_SLOTS))
    length = float(rng.uniform(*(float(v) for v in a["duration_s"])))
    start = float(rng.uniform(0.0, max(duration_s - length, 0.0)))
    outages = [{"anchor": anchor, "start_s": round(start, 4), "duration_s": round(length, 4)}] if fails else []
    drift = sample(rng, faults["baro_drift"]["tag_drift_pa_per_min"], "faults.baro_drift.tag_drift_pa_per_min")
    return {"uwb__nlos_bursts": bursts, "radio__silent": silent, "uwb__anchor_outages": outages,
            "baro__tag_drift_pa_per_min": round(drift, 4)}


@functools.lru_cache(maxsize=None)
def _scenario_kind_and_duration(name: str) -> tuple[str, float]:
    """(kind, duration_s) of a scenario file, parsed once per process (a 10^4-run plan draws 10^4 times)."""
    scn = config.load_scenario(name)
    return scn["kind"], float(scn["duration_s"])


@functools.lru_cache(maxsize=1)
def _distributions() -> Mapping[str, Any]:
    """scenarios/data/campaign.toml, parsed once per process (only read: `sample` takes values from it)."""
    return config.load_data("campaign")


def draw(name: str, run_seed: int, duration_s: float | None = None) -> dict[str, Any]:
    """The overrides (key path -> value, plain JSON) of run `run_seed` (a non-negative integer) of scenario
    `name`, `duration_s` long (default the scenario's; fault windows fall inside it, and it is then one of
    the overrides). Near-field scenarios get [parameters.nearfield] and their own [parameters.<name>]; every
    scenario gets the [faults]. Values are rounded to 1e-4 (0.1 mm, 0.1 ms) so the overrides print exactly."""
    if not isinstance(run_seed, (int, np.integer)) or isinstance(run_seed, bool) or run_seed < 0:
        raise ValueError(f"run_seed must be a non-negative integer, got {run_seed!r}")
    kind, own_duration_s = _scenario_kind_and_duration(name)
    dist = _distributions()
    rng = np.random.default_rng(np.random.SeedSequence([int(run_seed), zlib.crc32(name.encode()), DRAW_STREAM]))
    tables = ([NEARFIELD_TABLE] if kind == "nearfield" else []) + [name]
    overrides: dict[str, Any] = {}
    for table in tables:
        params = dist.get("parameters", {}).get(table, {})
        for key in sorted(params):
            value = sample(rng, params[key], f"campaign.parameters.{table}.{key}")
            overrides[key] = round(value, 4) if isinstance(value, float) else value
    length = float(own_duration_s if duration_s is None else duration_s)
    if not length > 0:
        raise ValueError(f"duration_s must be positive, got {duration_s!r}")
    overrides.update(draw_faults(rng, dist["faults"], length))
    if duration_s is not None:
        overrides["duration_s"] = length
    return overrides
