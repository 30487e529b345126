"""Realism target of issue 3: the plain WLS estimator on simulated drill tasks lands within 0.12-0.25 m
3D RMSE (the paper measured 0.158-0.176 m on the real cell, Table III)."""
import pytest

import scenarios


@pytest.mark.parametrize("task", ["task1", "task2", "task3"])
def test_wls_rmse_is_in_the_papers_range(run, task):
    from hrc_localizer.cell import load_cell
    from hrc_localizer.methods import make_estimator
    from hrc_localizer.evaluate import Track, metrics
    from hrc_localizer.pipeline import localize

    r = run(task, 1)
    cell = load_cell(scenarios.default_cell_path()).with_offsets(
        {a: (o, r.calibration_sd_m, r.range_sd_m) for a, o in r.calibrated_offsets_m.items()})
    sensors = [x for x in r.records if type(x).__name__ != "TruthSample"]
    m = metrics(Track.from_estimates(localize(sensors, cell, make_estimator("wls", cell))), *r.truth)
    assert 0.12 <= m["rmse_3d_m"] <= 0.25, m["rmse_3d_m"]
