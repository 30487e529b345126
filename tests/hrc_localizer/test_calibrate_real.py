"""Still-point calibration on the real logs in ../shared/datasets (skipped when absent): holds cut from the
motion capture (< 2 cm for >= 3 s), shortened until the motion checks accept them, against the calibration
from the whole flight (scripts/check_still_calibration.py prints the full tables; docs/calibration.md)."""
from __future__ import annotations

from pathlib import Path

import pytest

from hrc_localizer.cell import load_cell
from hrc_localizer.sensor_log import read_sensor_log
from hrc_localizer.still_points_check import real_log_check

DATASETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
LOGS = {"util": ("util-twr-obs-log1/log.csv", "util-twr-obs-log1/cell-8.toml"),
        "rcv": ("rcv-uwb/seq1/log.csv", "rcv-uwb/seq1/cell.toml")}
# Both logs hold the tag still only twice, on the floor, before and after the flight: far from the
# recommended >= 4 points over the working volume. Measured: offsets within 0.12 m of the flight's,
# robust-ekf RMSE 0.151 m (UTIL; mocap calibration 0.104, none 0.458) and 0.300 m (RCV; 0.256, 0.406).
MAX_OFFSET_DIFFERENCE_M = 0.15


@pytest.mark.parametrize("name", LOGS)
def test_still_points_cut_from_truth_calibrate_like_motion_capture(name):
    log_path, cell_path = (DATASETS / p for p in LOGS[name])
    if not log_path.exists():
        pytest.skip(f"the shared dataset is not available at {log_path.resolve()}")
    cell = load_cell(cell_path)
    check = real_log_check(read_sensor_log(log_path, cell), cell)
    assert len(check.windows) == 2
    for m, s in zip(check.mocap, check.still):
        assert abs(s.offset_m - m.offset_m) <= MAX_OFFSET_DIFFERENCE_M, (m, s)
    still, mocap, none = (c["rmse_3d_m"] for c in (check.locate_still, check.locate_mocap, check.locate_uncalibrated))
    assert still < none  # the holds recover most of what calibration buys ...
    assert still - mocap < 0.5 * (none - mocap)  # ... more than half of it
