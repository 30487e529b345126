"""Exact binomial confidence bounds for per-run event probabilities (violations, contacts)."""
from __future__ import annotations


def clopper_pearson_upper(events: int, runs: int, confidence: float = 0.95) -> float:
    """One-sided upper bound on a per-run probability after `events` in `runs` (Clopper-Pearson): with no
    event in n runs it is 1 - (1 - confidence)^(1/n), about 3/n at 95 %."""
    from scipy.stats import beta
    if runs <= 0:
        return 1.0
    if events >= runs:
        return 1.0
    return float(beta.ppf(confidence, events + 1, runs - events))
