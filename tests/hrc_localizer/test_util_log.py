"""Real data: the UTIL raw TWR log in ../shared/datasets/util-twr-obs-log1 (skipped when absent)."""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from hrc_localizer.calibrate import calibrate
from hrc_localizer.cell import load_cell
from hrc_localizer.methods import make_estimator
from hrc_localizer.evaluate import Track, metrics
from hrc_localizer.frontend import FrontendParams
from hrc_localizer.height import HeightParams
from hrc_localizer.pipeline import localize
from hrc_localizer.sensor_log import read_sensor_log

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets" / "util-twr-obs-log1"
pytestmark = pytest.mark.skipif(not (DATA / "log.csv").exists(),
                                reason=f"the shared UTIL log is not available at {DATA.resolve()}")
PLAIN = FrontendParams(height=HeightParams(dynamic=False))


@functools.lru_cache(maxsize=None)
def loaded(cell_name):
    cell = load_cell(DATA / f"{cell_name}.toml")
    return cell, read_sensor_log(DATA / "log.csv", cell)


@functools.lru_cache(maxsize=None)
def calibrated(cell_name):
    cell, log = loaded(cell_name)
    cals = calibrate(log, cell)
    return cell.with_offsets({c.anchor_id: (c.offset_m, c.offset_sd_m, c.range_sd_m) for c in cals}), cals


@functools.lru_cache(maxsize=None)
def result(cell_name, method, plain=False):
    cell, _ = calibrated(cell_name)
    _, log = loaded(cell_name)
    est = localize(log.sensor_records(), cell, make_estimator(method, cell), frontend_params=PLAIN if plain else FrontendParams())
    return metrics(Track.from_estimates(est), *log.truth())


def test_log_parses_cell8():
    cell, log = loaded("cell-8")
    assert log.anchor_ids == tuple("ABCDEFGH")
    assert log.ignored_columns == ()
    assert log.has_tag_baro and not log.has_base_baro and log.has_imu
    t, p = log.truth()
    assert len(t) > 10_000 and np.all(np.diff(t) >= 0)
    assert 60.0 < (t[-1] - t[0]) * 1e-9 < 70.0


def test_log_parses_low4_reports_ignored_columns():
    cell, log = loaded("cell-low4")
    assert set(log.anchor_ids) == {"A", "C", "F", "H"}
    assert set(log.ignored_columns) == {"range_B", "range_D", "range_E", "range_G"}


def test_calibration_finds_negative_offsets():
    cell, cals = calibrated("cell-8")
    assert [c.anchor_id for c in cals] == list("ABCDEFGH")
    for c in cals:
        assert -0.40 <= c.offset_m <= -0.15, c
        assert 0.0 < c.offset_sd_m < 0.1
        assert 0.02 < c.range_sd_m < 0.4


def test_robust_ekf_beats_plain_reference_cell8():
    ekf = result("cell-8", "robust-ekf")
    plain = result("cell-8", "wls", plain=True)
    assert ekf["rmse_3d_m"] <= 0.75 * plain["rmse_3d_m"]
    assert ekf["p95_m"] <= 0.75 * plain["p95_m"]
    assert 0.90 <= ekf["coverage_95"] <= 0.98
    assert ekf["frac_over_0_3m"] <= 0.01
    # single barometer z
    assert ekf["rmse_z_m"] <= 0.10


def test_own_wls_close_to_plain_reference_cell8():
    wls, plain = result("cell-8", "wls"), result("cell-8", "wls", plain=True)
    assert wls["rmse_3d_m"] <= 1.15 * plain["rmse_3d_m"]


def test_robust_ekf_beats_wls_low4():
    ekf, wls = result("cell-low4", "robust-ekf"), result("cell-low4", "wls")
    assert ekf["rmse_3d_m"] < wls["rmse_3d_m"]
    assert ekf["p95_m"] < wls["p95_m"]
