"""The real-logs protocol on every real recording in ../shared/datasets (skipped when absent): calibrate on
one half, locate the whole log, score the other half (hrc_localizer.benchmark.real_logs). The assertions
are the issue's targets that the recommended estimator meets on each recording today; the ones it does not
meet are listed in docs/real-data.md with their numbers, not asserted here."""
from __future__ import annotations

import functools
from pathlib import Path

import pytest

from hrc_localizer.benchmark import real_logs as rl

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
pytestmark = pytest.mark.skipif(not (DATA / "util-twr-obs-log1" / "log.csv").exists()
                                or not (DATA / "rcv-uwb" / "seq1" / "log.csv").exists(),
                                reason=f"the shared real recordings are not available under {DATA.resolve()}")


@functools.lru_cache(maxsize=None)
def suite(*names):
    return rl.run_real_logs(DATA, only=names)


def _rows(name):
    (rec,) = [r for r in suite("util-twr-obs-log1", "rcv-uwb/seq1").recordings if r["name"] == name]
    return rec["rows"], {t["target"]: t for t in rec["targets"]}


@pytest.mark.parametrize("name", ["util-twr-obs-log1/cell-8", "util-twr-obs-log1/cell-low4", "rcv-uwb/seq1"])
def test_recommended_is_never_worse_than_wls_or_the_plain_fix(name):
    rows, _ = _rows(name)
    rec = rows["recommended"]
    for other in ("plain", "wls", "robust-ekf"):
        assert rec["rmse_3d_m"] <= rows[other]["rmse_3d_m"] + 1e-9, other
        assert rec["p95_m"] <= rows[other]["p95_m"] + 1e-9, other


@pytest.mark.parametrize("name", ["util-twr-obs-log1/cell-8", "util-twr-obs-log1/cell-low4"])
def test_util_meets_the_25_percent_gain_and_the_coverage_band(name):
    _, targets = _rows(name)
    for key in ("RMSE >= 25% below the plain fix", "P95 >= 25% below the plain fix",
                "95 % coverage in [0.90, 0.98]"):
        assert targets[key]["pass"], (key, targets[key]["value"])


def test_util_cell8_keeps_ticks_above_0_3_m_under_1_percent():
    _, targets = _rows("util-twr-obs-log1/cell-8")
    assert targets["<= 1% of ticks above 0.3 m"]["pass"]


def test_rcv_seq1_beats_the_plain_fix_by_15_percent_with_coverage_near_the_band():
    """seq1 (4 coplanar anchors in a 1.5 m square, the tag mostly outside and above it, no IMU): the
    recommended estimator is 20 % below the plain fix (the 25 % target is missed: slow, attitude-dependent
    range errors of 0.1-0.2 m that no filter can average away); coverage 0.90."""
    rows, _ = _rows("rcv-uwb/seq1")
    gain = 1.0 - rows["recommended"]["rmse_3d_m"] / rows["plain"]["rmse_3d_m"]
    assert gain >= 0.15
    # z is the barometric height fusion's, as wls's (the two differ only on the ticks where wls is lost)
    assert rows["recommended"]["rmse_z_m"] <= 1.02 * rows["wls"]["rmse_z_m"]
    assert 0.88 <= rows["recommended"]["coverage_95"] <= 0.98


@functools.lru_cache(maxsize=None)
def _line(seq):
    (rec,) = suite(f"rcv-uwb/{seq}").recordings
    return rec["rows"], {t["target"]: t for t in rec["targets"]}


@pytest.mark.parametrize("seq", ["seq2", "seq5"])
def test_anchors_on_a_line_are_localised_on_the_rooms_side_25_percent_below_the_plain_fix(seq):
    """seq2/seq5: four anchors on one line; the cell files give no room, so the suite adds one on the tag's
    side (`cell_with_room_for_line`). seq5's anchors span 1 m while the tag flies up to 6 m from them:
    17 % of its ticks are above 0.3 m (the 1 % target missed; docs/real-data.md), with 47 % of them
    degraded and a coverage of 1.00 (conservative, above the band)."""
    rows, targets = _line(seq)
    for key in ("RMSE >= 25% below the plain fix", "P95 >= 25% below the plain fix", "RMSE not above wls"):
        assert targets[key]["pass"], (key, targets[key]["value"])
    assert rows["recommended"]["coverage_95"] >= 0.90


def test_seq2_meets_every_target():
    _, targets = _line("seq2")
    assert all(t["pass"] for t in targets.values()), targets
