"""Runs -> windows: the target is the truth at the window's last tick, windows never cross runs, and
the default split keeps training, validation and test seeds apart."""
from __future__ import annotations

import numpy as np

from hrc_localizer.learned import dataset as ds
from hrc_localizer.learned.features import WINDOW_T, Normalization
from tests.learned import synthetic

CELL = synthetic.paper_cell()
NORM = Normalization.for_room(synthetic.ROOM_MIN_M, synthetic.ROOM_MAX_M, CELL.positions_m())


def _run(seed, duration_s=5.0):
    return ds.run_features(f"syn/{seed}", synthetic.records(seed, duration_s), CELL, CELL.anchor_ids, NORM)


def test_run_features_ticks_at_20_hz_with_truth_at_every_tick():
    rf = _run(1)
    assert np.all(np.diff(rf.t_ns) == 50_000_000)
    assert rf.truth_ok.all()
    t, p = synthetic.trajectory(1, 5.0)
    np.testing.assert_allclose(rf.truth_m, p[: len(rf.t_ns)], atol=1e-9)


def test_windows_end_at_each_tick_and_target_its_truth():
    runs = [_run(1), _run(2, 3.0)]
    w = ds.make_windows(runs, NORM)
    m0, m1 = len(runs[0].t_ns), len(runs[1].t_ns)
    assert len(w) == (m0 - WINDOW_T + 1) + (m1 - WINDOW_T + 1)
    assert w.ranges.shape == (len(w), WINDOW_T, 4) and w.prior.shape == (len(w), WINDOW_T, 3)
    # first window of the second run starts at that run's first tick: no window mixes the two runs
    k = m0 - WINDOW_T + 1
    np.testing.assert_allclose(w.ranges[k], NORM.ranges_to_unit(runs[1].ranges_m[:WINDOW_T]), rtol=1e-6)
    np.testing.assert_allclose(w.target[k], NORM.pos_to_unit(runs[1].truth_m[WINDOW_T - 1]), rtol=1e-6)
    assert set(w.run[:k]) == {0} and set(w.run[k:]) == {1}


def test_stride_keeps_every_nth_window():
    rf = _run(1)
    assert len(ds.make_windows([rf], NORM, stride=3)) == len(range(WINDOW_T - 1, len(rf.t_ns), 3))


def test_default_split_seeds_are_disjoint_and_leave_the_test_seeds_alone():
    train, val = set(ds.TRAIN_SEEDS), set(ds.VAL_SEEDS)
    assert not train & val
    assert max(train | val) < ds.TEST_SEED_MIN
