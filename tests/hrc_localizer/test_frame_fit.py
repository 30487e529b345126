"""The anchor frame's shift `calibrate` fits from motion-capture truth (`hrc_localizer.frame_fit`): found
where the survey is off, kept only where it makes positions better on data it was not fitted on, none where
the survey is right, the anchors' geometry kept, written by the CLI; and on the real RCV seq1 (skipped when
the shared dataset is absent)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hrc_localizer.anchor_line import horizontally_collinear
from hrc_localizer.cell import RoomBox, load_cell, parse_cell
from hrc_localizer.cli import main
from hrc_localizer.frame_fit import MIN_GAIN, MIN_HALF_S, check_shift, fit_shift, shifted
from hrc_localizer.sensor_log import SensorLog, read_sensor_log, write_sensor_log
from tests.hrc_localizer import synth as S

ANCHORS = S.MIXED_ANCHORS
# a tag sweeping the cell, seen from each anchor over a wide range of directions (a tag circling the centre
# is seen from nearly one direction per anchor: a shift then is an offset, and moves no position)
TRAJ = S.Harmonic((0.0, 0.0, 1.2), (2.0, 1.8, 0.5), (23.0, 31.0, 17.0), (0.3, 1.1, 0.0))
OFFSETS = {"A": 0.2, "B": 0.3, "C": 0.25, "D": 0.15}
SURVEY_ERROR_M = np.array([0.15, -0.10, 0.05])  # where the anchors truly are, minus where the survey says
SURVEYED = S.make_cell({k: np.subtract(v, SURVEY_ERROR_M) for k, v in ANCHORS.items()})
ALIGNED = S.make_cell(ANCHORS)
DATASETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"


@pytest.fixture(scope="module")
def log() -> SensorLog:
    """60 s of a tag sweeping the cell: white range noise 0.05 m, slow errors 0.05 m (5 s), no IMU."""
    cfg = S.SynthConfig(duration_s=60.0, seed=3, range_sd_m=0.05, range_corr_sd_m=0.05, range_corr_tau_s=5.0,
                        baro_sd_pa=1.0, imu_rate_hz=None, offsets_m=OFFSETS)
    return SensorLog("synth.csv", tuple(S.generate(ANCHORS, TRAJ, cfg)), tuple(ANCHORS), (), True, True, False)


def test_a_survey_off_by_a_shift_is_found_and_kept(log):
    found = fit_shift(log, SURVEYED)
    assert np.abs(found - SURVEY_ERROR_M).max() < 0.05, found
    shift, line = check_shift(log, SURVEYED)
    assert shift is not None, line
    assert np.abs(np.subtract(shift.shift_m, SURVEY_ERROR_M)).max() < 0.05
    assert shift.rmse_with_m < (1 - MIN_GAIN) * shift.rmse_without_m
    assert line.startswith("anchor frame: shifted by")


def test_a_survey_that_is_right_is_kept_as_it_is(log):
    assert np.abs(fit_shift(log, ALIGNED)).max() < 0.05  # (the slow errors leave 0.04 m in x)
    shift, line = check_shift(log, ALIGNED)
    assert shift is None and "as surveyed" in line


def test_a_log_too_short_for_the_cross_check_is_not_shifted(log):
    short = SensorLog("short.csv", tuple(r for r in log.records if r.t_ns < 25e9), log.anchor_ids, (), True, True, False)
    assert 25.0 < 2 * MIN_HALF_S
    shift, line = check_shift(short, SURVEYED)
    assert shift is None and "not checked" in line


def test_the_shift_moves_every_anchor_alike_and_keeps_a_line_a_line():
    line_cell = S.make_cell({"A": (0.0, -2.0, 1.0), "B": (0.0, -0.5, 1.1), "C": (0.0, 1.0, 0.9), "D": (0.0, 2.5, 1.05)})
    line_cell = replace(line_cell, room=RoomBox((0.0, -4.0, 0.0), (6.0, 4.0, 3.0)))
    side = line_cell.room_side
    moved = shifted(line_cell, (0.04, 0.2, -0.05))
    assert np.allclose(moved.positions_m() - line_cell.positions_m(), (0.04, 0.2, -0.05))
    assert horizontally_collinear(moved.positions_m()) and moved.room_side is not None
    assert side is not None
    parse_cell(moved.to_toml())  # the cell loader accepts the moved line with its room


def test_calibrate_writes_the_shifted_anchors_and_says_so(log, tmp_path, capsys):
    write_sensor_log(tmp_path / "log.csv", log.records, anchor_ids=list(ANCHORS))
    (tmp_path / "cell.toml").write_text(SURVEYED.to_toml())
    assert main(["calibrate", str(tmp_path / "log.csv"), "--cell", str(tmp_path / "cell.toml"),
                 "--out", str(tmp_path / "cal.toml")]) == 0
    assert "anchor frame: shifted by" in capsys.readouterr().out
    text = (tmp_path / "cal.toml").read_text()
    assert "# the anchors are shifted by" in text
    cal = parse_cell(text)
    true = np.array(list(ANCHORS.values()), float)
    assert np.abs(cal.positions_m() - true).max() < 0.05  # back near where the anchors are
    assert np.abs(SURVEYED.positions_m() - true).max() > 0.14


def test_on_rcv_seq1_a_shift_is_kept_and_improves_the_other_half():
    log_path, cell_path = DATASETS / "rcv-uwb/seq1/log.csv", DATASETS / "rcv-uwb/seq1/cell.toml"
    if not log_path.exists():
        pytest.skip(f"the shared dataset is not available at {log_path.resolve()}")
    cell = load_cell(cell_path)
    shift, line = check_shift(read_sensor_log(log_path, cell), cell)
    assert shift is not None, line
    # measured (25 Dec 2026): every anchor's own fit moves it +0.11..+0.18 m in x, in both halves
    assert 0.05 < shift.shift_m[0] < 0.25, line
    assert shift.rmse_with_m < 0.95 * shift.rmse_without_m, line
