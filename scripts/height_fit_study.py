"""How far the ranges' own height is from the barometric one on a recording: the `height_fit` integrity
check's statistic (the 5 s window median of fix z - fused z, m) over a whole log, with the recommended
estimator, as `locate` runs it. Used for docs/integrity.md ("Barometric height against the ranges").

    python scripts/height_fit_study.py LOG.csv CELL.toml [CELL.toml ...]
"""
from __future__ import annotations

import json
import math
import sys

from hrc_localizer.cli._common import load_inputs
from hrc_localizer.integrity import IntegrityMonitor
from hrc_localizer.integrity.height_fit import HeightFit
from hrc_localizer.methods import build, resolve
from hrc_localizer.pipeline import localize


def study(log_path: str, cell_path: str) -> dict:
    cell, log = load_inputs(log_path, cell_path)
    monitor = IntegrityMonitor(cell)
    check = next(c for c in monitor.checks if isinstance(c, HeightFit))
    values, informative = [], [0]
    step, disagreement = check.step, check._disagreement

    def counted(inputs, estimate):
        d = disagreement(inputs, estimate)
        informative[0] += d is not None
        return d

    def recorded(inputs, estimate, previous):
        result = step(inputs, estimate, previous)
        values.append(result.value)
        return result

    check._disagreement, check.step = counted, recorded
    estimates = localize(log.sensor_records(), cell, build(resolve(None, cell, None), cell), monitor=monitor)
    judged = [v for v in values if math.isfinite(v)]
    return {"log": log_path, "cell": cell_path, "ticks": len(estimates), "informative_fixes": informative[0],
            "judged_ticks": len(judged), "window_median_min_m": min(judged, default=None),
            "window_median_max_m": max(judged, default=None),
            "flagged_ticks": sum("barometric height contradicted" in (e.reason or "") for e in estimates),
            "z_widened_ticks": sum(abs(v) > check.p.widen_above_m for v in judged) if check.p.widen_above_m else 0}


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    for cell_path in sys.argv[2:]:
        print(json.dumps(study(sys.argv[1], cell_path)))
