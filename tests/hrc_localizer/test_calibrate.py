"""Calibration against motion capture refuses impossible data (issue 11, finding 3): impossible ranges are
dropped like the front end drops them, an anchor with many of them, an offset beyond +-1 m and a residual
spread beyond 0.5 m are one-line errors naming the anchor, and no cell file is written."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firmware_io.records import RangeFrame
from hrc_localizer.calibrate import MAX_ABS_OFFSET_M, calibrate
from hrc_localizer.cli import EXIT_BAD_INPUT, main
from hrc_localizer.errors import InputError
from hrc_localizer.frontend import Frontend, max_plausible_range_m, plausible_range
from hrc_localizer.sensor_log import SensorLog, write_sensor_log
from tests.hrc_localizer import synth as S

OFFSETS = {"A": -0.21, "B": -0.34, "C": 0.17, "D": 0.28}
TRAJ = S.Harmonic((0.0, 0.0, 1.0), (1.5, 1.2, 0.3), (23.0, 31.0, 17.0), (0.3, 1.1, 0.0))
CELL = S.make_cell(S.PAPER_ANCHORS)


@pytest.fixture(scope="module")
def log() -> SensorLog:
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=30.0, seed=5, range_sd_m=0.05, offsets_m=OFFSETS))
    return SensorLog("log.csv", tuple(recs), tuple(S.PAPER_ANCHORS), (), True, True, True)


def corrupt(log: SensorLog, anchor: str, fn, every: int = 1) -> SensorLog:
    """`log` with fn(range) in place of every `every`-th range of `anchor`."""
    out, k = [], 0
    for r in log.records:
        if isinstance(r, RangeFrame) and anchor in r.ranges_m:
            if k % every == 0:
                r = dataclasses.replace(r, ranges_m={**r.ranges_m, anchor: fn(r.ranges_m[anchor])})
            k += 1
        out.append(r)
    return dataclasses.replace(log, records=tuple(out))


def test_plausible_range_is_the_front_end_rule():
    max_r = max_plausible_range_m(CELL)
    assert max_r == pytest.approx(np.hypot(4.97, 4.97) + 5.0)
    values = np.array([np.nan, np.inf, -np.inf, -1.0, 0.0, 3.0, max_r - 1e-6, max_r, 1e9])
    want = [False, False, False, False, False, True, True, False, False]
    assert plausible_range(values, max_r).tolist() == want
    assert [bool(plausible_range(float(v), max_r)) for v in values] == want
    fe = Frontend(CELL)  # the front end drops exactly these
    fe.feed(RangeFrame(0, {"A": float(v) for v in values[:1]}))
    for i, v in enumerate(values):
        fe.feed(RangeFrame(i, {"A": float(v)}))
    assert fe.tick(100).rejected_ranges == 1 + want.count(False)


def test_clean_log_calibrates(log):
    cals = {c.anchor_id: c for c in calibrate(log, CELL)}
    for a, off in OFFSETS.items():
        assert cals[a].offset_m == pytest.approx(off, abs=0.01)
        assert cals[a].n_impossible == 0


@pytest.mark.parametrize("name, fn", [("negative", lambda r: -r), ("1e9", lambda r: 1e9), ("NaN", lambda r: float("nan")),
                                      ("zero", lambda r: 0.0), ("62 m", lambda r: 62.0)])
def test_all_impossible_ranges_are_refused_naming_the_anchor(log, name, fn):
    with pytest.raises(InputError, match=r"anchor B: \d+ of \d+ ranges are impossible"):
        calibrate(corrupt(log, "B", fn), CELL)


def test_a_few_impossible_ranges_are_dropped_and_counted(log):
    bad = corrupt(log, "C", lambda r: -r, every=50)  # 2 %: within what real ranging gives
    cals = {c.anchor_id: c for c in calibrate(bad, CELL)}
    assert cals["C"].n_impossible == pytest.approx(len([r for r in log.records if isinstance(r, RangeFrame)]) / 50, abs=1)
    assert cals["C"].offset_m == pytest.approx(OFFSETS["C"], abs=0.01)  # the negative ones do not pull it


def test_half_impossible_is_refused(log):
    with pytest.raises(InputError, match="anchor D: .* impossible"):
        calibrate(corrupt(log, "D", lambda r: 1e9, every=2), CELL)


def test_offset_beyond_the_bound_is_refused(log):
    with pytest.raises(InputError, match=rf"anchor A: offset \+1\.29\d m is beyond the \+-{MAX_ABS_OFFSET_M} m limit"):
        calibrate(corrupt(log, "A", lambda r: r + 1.5), CELL)


def test_truth_of_another_layout_is_refused(log):
    pos = dict(S.PAPER_ANCHORS)
    swapped = S.make_cell({**pos, "A": pos["C"], "C": pos["A"]})  # a miswired pair of anchors
    with pytest.raises(InputError, match=r"anchor A: the residuals spread .* m .* do not fit"):
        calibrate(log, swapped)


def test_cli_refuses_in_one_line_and_writes_nothing(log, tmp_path, capsys):
    write_sensor_log(tmp_path / "log.csv", corrupt(log, "B", lambda r: -r).records, anchor_ids=list(S.PAPER_ANCHORS))
    (tmp_path / "cell.toml").write_text(S.PAPER_CELL_TOML)
    rc = main(["calibrate", str(tmp_path / "log.csv"), "--cell", str(tmp_path / "cell.toml"), "--out", str(tmp_path / "c2.toml")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT
    assert len(err.strip().splitlines()) == 1 and "anchor B" in err and "impossible" in err
    assert not (tmp_path / "c2.toml").exists()


def test_cli_checks_the_output_directory_first(tmp_path, capsys):
    (tmp_path / "cell.toml").write_text(S.PAPER_CELL_TOML)
    rc = main(["calibrate", str(tmp_path / "missing-log.csv"), "--cell", str(tmp_path / "cell.toml"),
               "--out", str(tmp_path / "no-such-dir" / "c2.toml")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "no-such-dir" in err and "does not exist" in err
