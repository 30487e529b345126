"""Seed lists for the benchmark and the guard against benchmarking on seeds a learned model trained on.

`parse_seeds("101..103")` -> [101, 102, 103]; `parse_seeds("101,105,109")` -> [101, 105, 109].
The training seeds come from every shipped model manifest (`models/*.json`, keys `training.train_seeds`
and `training.val_seeds`) plus the learned package's default split (`hrc_localizer.learned.dataset`).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from hrc_localizer.errors import InputError

DEFAULT_SEEDS = (101, 102, 103)  # three held-out runs, like the paper's Seq 1-3
# Used when hrc_localizer.learned cannot be imported: its documented default split (train 1-6, val 7-8).
FALLBACK_TRAINING_SEEDS = frozenset(range(1, 9))

_RANGE = re.compile(r"^\s*(-?\d+)\s*\.\.\s*(-?\d+)\s*$")


def parse_seeds(text: str) -> list[int]:
    """Parse `N..M` (inclusive) or `N,M,K` (or a single `N`); `InputError` on anything else.
    Seeds must be non-negative, unique, and at most 1000 of them."""
    s = str(text).strip()
    m = _RANGE.match(s)
    if m:
        a, b = int(m.group(1)), int(m.group(2))
        if b < a:
            raise InputError(f"--seeds {s!r}: the range end {b} is below its start {a}")
        seeds = list(range(a, b + 1))
    else:
        parts = [p.strip() for p in s.split(",")]
        if not s or any(not re.fullmatch(r"-?\d+", p) for p in parts):
            raise InputError(f"--seeds {s!r}: expected N..M or a comma list N,M,K of integers")
        seeds = [int(p) for p in parts]
    if any(x < 0 for x in seeds):
        raise InputError(f"--seeds {s!r}: seeds must be >= 0")
    if len(set(seeds)) != len(seeds):
        raise InputError(f"--seeds {s!r}: a seed is repeated")
    if len(seeds) > 1000:
        raise InputError(f"--seeds {s!r}: {len(seeds)} seeds is too many (at most 1000)")
    return seeds


def training_seeds(models_dir: str | Path | None = None) -> dict[str, set[int]]:
    """{source: seeds used for training or validation}. Sources: each manifest file name under
    `models_dir` (default: the learned package's models directory) and `"learned default split"`."""
    out: dict[str, set[int]] = {}
    try:
        from hrc_localizer.learned import dataset
        out["learned default split"] = set(dataset.TRAIN_SEEDS) | set(dataset.VAL_SEEDS)
    except Exception:  # noqa: BLE001 - learned package absent or broken: use its documented split
        out["learned default split"] = set(FALLBACK_TRAINING_SEEDS)
    if models_dir is None:
        try:
            from hrc_localizer.learned.manifest import models_dir as _md
            models_dir = _md()
        except Exception:  # noqa: BLE001
            models_dir = Path(__file__).resolve().parents[2] / "models"
    d = Path(models_dir)
    if d.is_dir():
        for mf in sorted(d.glob("*.json")):
            try:
                training = json.loads(mf.read_text(encoding="utf-8")).get("training", {})
            except (OSError, ValueError, AttributeError):
                continue
            if not isinstance(training, dict):
                continue
            seeds = set()
            for key in ("train_seeds", "val_seeds"):
                seeds |= {int(x) for x in training.get(key, []) or []}
            if seeds:
                out[mf.name] = seeds
    return out


def check_seeds(seeds: list[int], allow_overlap: bool = False, models_dir: str | Path | None = None,
                warn=None) -> list[str]:
    """Refuse (`InputError`) seeds that a model trained or validated on; with `allow_overlap`, return
    (and pass to `warn`) loud warning lines instead. Returns [] when there is no overlap."""
    problems = []
    for source, used in training_seeds(models_dir).items():
        both = sorted(set(seeds) & used)
        if both:
            problems.append(f"seeds {both} were used for training/validation ({source})")
    if problems and not allow_overlap:
        raise InputError("; ".join(problems) + ": benchmark on held-out seeds (default "
                         f"{DEFAULT_SEEDS[0]}..{DEFAULT_SEEDS[-1]}) or pass --allow-training-seeds")
    lines = [f"WARNING: {p}: learned-model numbers are NOT held-out results" for p in problems]
    if warn is not None:
        for line in lines:
            warn(line)
    return lines
