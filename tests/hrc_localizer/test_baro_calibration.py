"""The tag barometer's offset (cell `barometer.tag_offset_m`): simulated, fitted by `calibrate`, applied by
the height fusion; swapped barometers refused at calibration."""
from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pytest

import scenarios
from firmware_io.records import SensorRecord
from hrc_localizer import faults as F
from hrc_localizer.baro_calibration import calibrate_barometer, with_tag_offset
from hrc_localizer.cell import load_cell, parse_cell
from hrc_localizer.errors import InputError
from hrc_localizer.frontend import Frontend
from hrc_localizer.pipeline import ticks
from hrc_localizer.scenario_bridge import to_cell_spec
from hrc_localizer.sensor_log import SensorLog

PAPER = load_cell(scenarios.default_cell_path())
UNZEROED_M = 0.6  # a tag barometer 7 Pa low against the base one: 0.6 m high


def _offset(cell, offset_m):
    return replace(cell, barometer=replace(cell.barometer, tag_offset_m=offset_m))


@functools.lru_cache(maxsize=None)
def _log(task: str, offset_m: float, swapped: bool = False) -> SensorLog:
    """A simulated log of the paper cell whose tag barometer reads `offset_m` high."""
    run = scenarios.simulate(task, 4, to_cell_spec(_offset(PAPER, offset_m)), duration_s=30.0)
    records: tuple[SensorRecord, ...] = tuple(run.records)
    if swapped:
        records = tuple(F.inject(records, F.SwappedBaros(), 0.0))
    return SensorLog("sim", records, tuple(PAPER.anchor_ids), (), True, True, True)


def _height_error_m(log: SensorLog, cell) -> float:
    """Mean raw referenced tag height minus the true z (m)."""
    from hrc_localizer.evaluate import interpolate_truth
    hs = [h for inputs in ticks(log.sensor_records(), Frontend(cell)) for h in inputs.new_heights]
    t = np.array([h.t_ns for h in hs])
    tt, tp = log.truth()
    p, ok = interpolate_truth(t, np.asarray(tt), tp)
    return float(np.mean(np.array([h.z_m for h in hs])[ok] - p[ok, 2]))


def test_an_unzeroed_tag_barometer_is_fitted_and_then_cancels():
    log = _log("task3", UNZEROED_M)
    assert abs(_height_error_m(log, PAPER) - UNZEROED_M) < 0.05  # what an uncalibrated cell believes
    cal = calibrate_barometer(log, PAPER)
    assert abs(cal.tag_offset_m - UNZEROED_M) < 0.05 and cal.offset_sd_m < 0.03
    assert cal.slope is not None and abs(cal.slope) < 0.2
    assert abs(_height_error_m(log, with_tag_offset(PAPER, cal))) < 0.03


def test_a_zeroed_pair_is_left_to_the_estimator_and_refitting_adds_to_the_cells_offset():
    cal = calibrate_barometer(_log("task3", 0.0), PAPER)
    assert abs(cal.measured_m) < 0.05 and not cal.applied and with_tag_offset(PAPER, cal) is PAPER
    assert "left to the estimator" in cal.line()
    again = calibrate_barometer(_log("task3", UNZEROED_M), _offset(PAPER, 0.2))
    assert again.applied and abs(again.tag_offset_m - UNZEROED_M) < 0.05  # the cell's 0.2 plus the 0.4 measured
    assert "written to the cell" in again.line()


def test_swapped_barometers_are_refused_at_calibration():
    with pytest.raises(InputError, match="tag and base barometers swapped"):
        calibrate_barometer(_log("task3", 0.0, swapped=True), PAPER, "swapped.csv")


def test_without_a_base_barometer_nothing_is_fitted():
    single = replace(PAPER, barometer=replace(PAPER.barometer, base_height_m=None, start_height_m=1.0))
    assert calibrate_barometer(_log("task3", 0.0), single) is None


def test_the_cell_file_keeps_the_offset_and_refuses_an_impossible_one():
    text = PAPER.to_toml()
    assert "tag_offset_m" not in text  # a zeroed pair writes nothing
    back = parse_cell(_offset(PAPER, 0.3142).to_toml())
    assert back.barometer.tag_offset_m == pytest.approx(0.3142)
    with pytest.raises(InputError, match="barometer.tag_offset_m.*more than two MS5611"):
        parse_cell(text.replace("[barometer]\n", "[barometer]\ntag_offset_m = 40.0\n"))


def test_calibrate_cli_writes_the_offset(tmp_path, capsys):
    from hrc_localizer.cli import main
    from hrc_localizer.sensor_log import write_sensor_log
    log = _log("task3", UNZEROED_M)
    csv, cell_file, out = tmp_path / "log.csv", tmp_path / "cell.toml", tmp_path / "cal.toml"
    write_sensor_log(csv, log.records, anchor_ids=log.anchor_ids)
    cell_file.write_text(PAPER.to_toml())
    assert main(["calibrate", str(csv), "--cell", str(cell_file), "--out", str(out)]) == 0
    assert "barometer: the tag's height reads +0.5" in capsys.readouterr().out  # +0.586: the pair's residual cm
    assert abs(load_cell(out).barometer.tag_offset_m - UNZEROED_M) < 0.05


def test_still_points_at_several_heights_measure_the_offset_too(tmp_path, capsys):
    from hrc_localizer.cli import main
    from hrc_localizer.sensor_log import write_sensor_log
    from hrc_localizer.still_points import write_points
    from hrc_localizer.still_points_check import simulated_session
    session = simulated_session(4, 5.0, seed=1, on_stand=True, tag_baro_offset_m=UNZEROED_M)
    write_sensor_log(tmp_path / "log.csv", session.log.records, anchor_ids=list(session.cell.anchor_ids))
    (tmp_path / "cell.toml").write_text(session.cell.to_toml())
    write_points(tmp_path / "points.csv", [(p.t_start_ns * 1e-9, p.t_end_ns * 1e-9, p.p_m) for p in session.points])
    assert main(["calibrate", str(tmp_path / "log.csv"), "--cell", str(tmp_path / "cell.toml"),
                 "--points", str(tmp_path / "points.csv"), "--out", str(tmp_path / "cal.toml")]) == 0
    assert "written to the cell" in capsys.readouterr().out
    assert abs(load_cell(tmp_path / "cal.toml").barometer.tag_offset_m - UNZEROED_M) < 0.05
