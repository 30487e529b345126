"""Calibration without motion capture (`calibrate --points`): the points file, the motion checks, the
refusals, and the recovery of the simulator's true offsets."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firmware_io.records import TruthSample
from hrc_localizer.cell import load_cell
from hrc_localizer.cli import EXIT_BAD_INPUT, main
from hrc_localizer.errors import InputError
from hrc_localizer.sensor_log import SensorLog, write_sensor_log
from hrc_localizer.still_points import (COLUMNS, StillPoint, calibrate_still_points, read_points,
                                        still_windows_from_truth, write_points)
from hrc_localizer.still_points_check import offset_errors, simulated_session
from tests.hrc_localizer import synth as S

HEADER = ",".join(COLUMNS)
STAND_TOLERANCE_M = 0.03  # on a stand, 4 points x 5 s: measured RMS error 0.010 m over 20 seeds
HAND_TOLERANCE_M = 0.15   # hand-held: the body's NLOS bias stays in (measured up to 0.09 m mean, one anchor)


@pytest.fixture(scope="module")
def session():
    return simulated_session(4, 5.0, seed=1, on_stand=True)


def shifted(point: StillPoint, by_s: float) -> StillPoint:
    return dataclasses.replace(point, t_start_ns=point.t_start_ns + round(by_s * 1e9),
                               t_end_ns=point.t_end_ns + round(by_s * 1e9))


# --- recovery of known offsets -------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovers_the_simulators_offsets_on_a_stand(seed):
    err, sd, _ = offset_errors(simulated_session(4, 5.0, seed, on_stand=True))  # holds near furniture may be dropped
    assert np.all(np.abs(err) <= STAND_TOLERANCE_M), err
    assert np.all(np.abs(err) <= 2 * sd), (err, sd)  # the claimed sd covers the error


def test_hand_held_offsets_are_within_the_bodys_bias():
    err, _, _ = offset_errors(simulated_session(4, 5.0, seed=1, on_stand=False))
    assert np.all(np.abs(err) <= HAND_TOLERANCE_M), err


def test_cli_end_to_end_writes_the_offsets(session, tmp_path, capsys):
    write_sensor_log(tmp_path / "log.csv", session.log.records, anchor_ids=list(session.cell.anchor_ids))
    (tmp_path / "cell.toml").write_text(session.cell.to_toml())
    write_points(tmp_path / "points.csv", [(p.t_start_ns * 1e-9, p.t_end_ns * 1e-9, p.p_m) for p in session.points],
                 comments=["four holds of 5 s"])
    rc = main(["calibrate", str(tmp_path / "log.csv"), "--cell", str(tmp_path / "cell.toml"),
               "--points", str(tmp_path / "points.csv"), "--out", str(tmp_path / "cal.toml")])
    out = capsys.readouterr().out
    assert rc == 0
    cal = load_cell(tmp_path / "cal.toml")
    for a in cal.anchors:
        assert a.range_offset_m == pytest.approx(session.true_offsets_m[a.id], abs=STAND_TOLERANCE_M)
        assert a.range_offset_sd_m > 0 and a.range_sd_m >= 0.10  # never below the cell's prior noise sd
    assert out.count("\n") >= 4 + 4  # a row per window and per anchor


def test_the_noise_sd_never_drops_below_the_cells_prior(session):
    tight = dataclasses.replace(session.cell, anchors=tuple(dataclasses.replace(a, range_sd_m=0.25)
                                                           for a in session.cell.anchors))
    cals, _ = calibrate_still_points(session.log, tight, session.points, "p.csv")
    assert all(c.range_sd_m >= 0.25 for c in cals)


# --- motion and data refusals --------------------------------------------------------------------------

def test_a_window_that_includes_a_carry_is_refused(session):
    points = list(session.points)
    points[1] = shifted(points[1], 3.0)  # the window now covers the carry to the third point
    with pytest.raises(InputError, match=r"p\.csv:3: window .* the ranges drift by .* the tag moved"):
        calibrate_still_points(session.log, session.cell, points, "p.csv")


def test_the_imu_sees_motion_the_ranges_miss(tmp_path):
    """A tag shaken by 3 cm at 2 Hz: ranges change by < 0.15 m, the IMU reads ~3.4 m/s^2 RMS."""
    p0 = (0.5, -0.3, 1.0)
    shaken = S.Harmonic(p0, (0.03, 0.0, 0.0), (0.5, 1.0, 1.0))
    recs = S.generate(S.PAPER_ANCHORS, shaken, S.SynthConfig(duration_s=10.0, seed=2, range_sd_m=0.02))
    recs += [dataclasses.replace(r, t_ns=r.t_ns + 20_000_000_000) for r in
             S.generate(S.PAPER_ANCHORS, S.static((-0.5, 0.5, 1.2)), S.SynthConfig(duration_s=10.0, seed=3, range_sd_m=0.02))]
    log = SensorLog("log", tuple(r for r in recs if not isinstance(r, TruthSample)), tuple(S.PAPER_ANCHORS), (), True, True, True)
    points = [StillPoint(2, 1_000_000_000, 9_000_000_000, p0), StillPoint(3, 21_000_000_000, 29_000_000_000, (-0.5, 0.5, 1.2))]
    with pytest.raises(InputError, match=r"p\.csv:2: .* the tag moved \(IMU acceleration"):
        calibrate_still_points(log, S.make_cell(S.PAPER_ANCHORS), points, "p.csv")


def test_a_window_without_ranges_is_refused(session):
    end = max(r.t_ns for r in session.log.records)
    points = [*session.points, StillPoint(9, end + 10_000_000_000, end + 15_000_000_000, (0.0, 0.0, 1.0))]
    with pytest.raises(InputError, match=r"p\.csv:9: window .* no UWB ranges"):
        calibrate_still_points(session.log, session.cell, points, "p.csv")


def test_wrong_coordinates_are_refused(session):
    points = list(session.points)
    p = points[2].p_m
    points[2] = dataclasses.replace(points[2], p_m=(p[0] + 1.2, p[1] - 0.9, p[2]))
    with pytest.raises(InputError, match=r"p\.csv:4: window .* do not fit the surveyed point"):
        calibrate_still_points(session.log, session.cell, points, "p.csv")


def test_an_anchor_seen_at_one_point_only_is_refused(session):
    with pytest.raises(InputError, match=r"anchor A: ranges in 1 still window"):
        calibrate_still_points(session.log, session.cell, session.points[:1], "p.csv")


def test_an_offset_beyond_the_bound_is_refused(session):
    records = tuple(dataclasses.replace(r, ranges_m={**r.ranges_m, "C": r.ranges_m["C"] + 1.5})
                    if getattr(r, "ranges_m", None) and "C" in r.ranges_m else r for r in session.log.records)
    with pytest.raises(InputError, match=r"anchor C: offset .* beyond the \+-1\.0 m limit"):
        calibrate_still_points(dataclasses.replace(session.log, records=records), session.cell, session.points, "p.csv")


def test_negative_ranges_are_refused(session):
    records = tuple(dataclasses.replace(r, ranges_m={**r.ranges_m, "B": -r.ranges_m["B"]})
                    if getattr(r, "ranges_m", None) and "B" in r.ranges_m else r for r in session.log.records)
    with pytest.raises(InputError, match=r"anchor B: \d+ of \d+ ranges are impossible"):
        calibrate_still_points(dataclasses.replace(session.log, records=records), session.cell, session.points, "p.csv")


# --- the points file -----------------------------------------------------------------------------------

ROW = "1.0,6.0,0.5,-1.0,1.5"
BAD_FILES = {
    "empty": ("", r"points\.csv: empty points file"),
    "header only": (HEADER, r"points\.csv: no still points"),
    "wrong header": ("t0,t1,x,y,z\n" + ROW, r"points\.csv:1: the header must name"),
    "missing column": ("t_start_s,t_end_s,x_m,y_m\n1,6,0,0", r"points\.csv:1: the header must name"),
    "not a number": (f"{HEADER}\n{ROW}\n10.0,15.0,abc,0,1", r"points\.csv:3: column 'x_m': 'abc' is not a number"),
    "nan": (f"{HEADER}\n{ROW}\n10.0,15.0,nan,0,1", r"points\.csv:3: column 'x_m': 'nan' is not a finite number"),
    "fields": (f"{HEADER}\n{ROW}\n10.0,15.0,0,0", r"points\.csv:3: row has 4 fields"),
    "end before start": (f"{HEADER}\n# a comment\n8.0,6.0,0,0,1", r"points\.csv:3: t_end_s 6\.0 is not after t_start_s 8\.0"),
    "too short": (f"{HEADER}\n1.0,2.5,0,0,1", r"points\.csv:2: the window is 1\.50 s"),
    "overlap": (f"{HEADER}\n{ROW}\n5.0,9.0,0,0,1", r"points\.csv:3: the window overlaps the one on line 2"),
}


@pytest.mark.parametrize("case", BAD_FILES)
def test_malformed_points_files_name_the_line(case, tmp_path):
    text, want = BAD_FILES[case]
    (tmp_path / "points.csv").write_text(text + "\n")
    with pytest.raises(InputError, match=want):
        read_points(tmp_path / "points.csv")


def test_points_file_with_bom_and_comments(tmp_path):
    (tmp_path / "points.csv").write_bytes(("\ufeff# survey of 3 May\n" + "x_m,y_m,z_m,t_start_s,t_end_s\n"
                                           "0.5,-1.0,1.5,1.0,6.0\n").encode("utf-8"))
    (p,) = read_points(tmp_path / "points.csv")
    assert p.line == 3 and p.t_start_ns == 1_000_000_000 and p.t_end_ns == 6_000_000_000 and p.p_m == (0.5, -1.0, 1.5)


def test_cli_reads_the_points_before_the_log(tmp_path, capsys):
    (tmp_path / "cell.toml").write_text(S.PAPER_CELL_TOML)
    (tmp_path / "points.csv").write_text(f"{HEADER}\n1,2,3\n")
    rc = main(["calibrate", str(tmp_path / "no-log.csv"), "--cell", str(tmp_path / "cell.toml"),
               "--points", str(tmp_path / "points.csv"), "--out", str(tmp_path / "cal.toml")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "points.csv:2" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "cal.toml").exists()


# --- windows from truth ----------------------------------------------------------------------------------

def test_still_windows_from_truth_find_the_holds():
    s = simulated_session(3, 5.0, seed=4)
    windows = still_windows_from_truth(*s.truth, max_motion_m=0.02, min_duration_s=3.0)
    assert len(windows) == 3
    for (t0, t1, pos), hold in zip(windows, s.points):
        assert t0 <= hold.t_start_ns * 1e-9 and t1 >= hold.t_end_ns * 1e-9  # the hold lies inside
        assert np.linalg.norm(np.array(pos) - hold.p_m) < 0.01
