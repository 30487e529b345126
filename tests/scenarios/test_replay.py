"""`scenarios.replay` and `simulate --trajectory`: a user's own truth path simulated in their cell."""
from __future__ import annotations

import numpy as np
import pytest

import scenarios
from firmware_io.records import ImuSample, RangeFrame, TruthSample
from hrc_localizer.cell import load_cell
from hrc_localizer.cli import main
from hrc_localizer.scenario_bridge import paper_cell_spec
from hrc_localizer.sensor_log import read_sensor_log, write_sensor_log


def _path(duration_s=20.0, step_s=0.01):
    """A figure-eight at hand height with a 3 s pause from 8 s on, sampled like a motion-capture truth."""
    t = np.arange(0.0, duration_s, step_s)
    tau = np.where(t < 8.0, t, np.maximum(t - 3.0, 8.0))  # the path's own clock stands still during the pause
    p = np.column_stack([1.2 * np.sin(0.3 * tau), 0.8 * np.sin(0.6 * tau), 1.0 + 0.3 * np.sin(0.2 * tau)])
    return t, p


def test_replay_follows_the_given_path_and_is_deterministic():
    t, p = _path()
    a = scenarios.replay(t, p, 3, paper_cell_spec())
    b = scenarios.replay(t, p, 3, paper_cell_spec())
    assert repr(a.records) == repr(b.records)  # records compare by identity; their fields by repr
    tt, tp = a.truth
    ref = np.column_stack([np.interp(tt * 1e-9, t, p[:, k]) for k in range(3)])
    assert np.max(np.abs(tp - ref)) < 0.03          # smoothed over 0.1 s, not moved
    assert abs(tt[-1] * 1e-9 - t[-1]) < 0.1
    assert any(isinstance(r, RangeFrame) for r in a.records) and any(isinstance(r, ImuSample) for r in a.records)
    assert repr(scenarios.replay(t, p, 4, paper_cell_spec()).records) != repr(a.records)


def test_replay_boxes_block_lines_of_sight():
    t, p = _path(10.0)
    clear = scenarios.replay(t, p, 1, paper_cell_spec())
    wall = {"name": "wall", "material": "metal", "min_m": [-3.4, 0.5, 0.0], "max_m": [3.4, 0.7, 2.5]}
    blocked = scenarios.replay(t, p, 1, paper_cell_spec(), boxes=[wall])
    assert sum(blocked.ranges.nlos_fraction().values()) > sum(clear.ranges.nlos_fraction().values()) + 0.3


def test_replay_refuses_a_path_that_goes_back_in_time():
    with pytest.raises(ValueError, match="increasing times"):
        scenarios.replay(np.array([0.0, 1.0, 1.0, 2.0]), np.zeros((4, 3)), 0, paper_cell_spec())


def test_simulate_trajectory_replays_a_logs_truth_in_its_cell(tmp_path):
    t, p = _path(12.0)
    src = tmp_path / "mine.csv"
    write_sensor_log(src, [TruthSample(int(round(ti * 1e9)), tuple(map(float, pi))) for ti, pi in zip(t, p)],
                     anchor_ids=())
    assert main(["simulate", "--trajectory", str(src), "--seed", "2", "--out", str(tmp_path / "out")]) == 0
    cell = load_cell(tmp_path / "out" / "cell.toml")
    log = read_sensor_log(tmp_path / "out" / "log.csv", cell)
    tt, tp = log.truth()
    assert abs((tt[-1] - tt[0]) * 1e-9 - 12.0) < 0.2
    ref = np.column_stack([np.interp(tt * 1e-9, t, p[:, k]) for k in range(3)])
    assert np.max(np.abs(tp - ref)) < 0.03


@pytest.mark.parametrize("argv, message", [
    ([], "give either --scenario NAME or --trajectory LOG.csv"),
    (["--scenario", "task1", "--trajectory", "x.csv"], "give either --scenario NAME or --trajectory LOG.csv"),
])
def test_simulate_needs_exactly_one_source(argv, message, tmp_path, capsys):
    assert main(["simulate", *argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_simulate_trajectory_without_truth_is_a_one_line_error(tmp_path, capsys):
    src = tmp_path / "no-truth.csv"
    src.write_text("t_s,range_A\n0.0,1.0\n0.1,1.1\n")
    assert main(["simulate", "--trajectory", str(src), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "needs at least 4 truth samples" in err and err.strip().count("\n") == 0
