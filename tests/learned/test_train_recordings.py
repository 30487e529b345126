"""Training on the user's own recordings: each log checked against its cell, validation split by
recording or by time (never by window), recordings weighted against simulation, replays of their truth
paths, argument errors before any work, and the manifest naming every log by path and sha256."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from hrc_localizer.cell import Anchor
from hrc_localizer.cli import main
from hrc_localizer.errors import InputError
from hrc_localizer.sensor_log import read_sensor_log, write_sensor_log
from tests.learned import synthetic
from tests.learned.conftest import needs_torch


def _log(tmp_path, seed=1, duration_s=30.0, name="rec"):
    path = tmp_path / f"{name}.csv"
    write_sensor_log(path, synthetic.records(seed, duration_s), anchor_ids=synthetic.paper_cell().anchor_ids)
    return path


def _cell_file(tmp_path, cell, name="cell.toml"):
    path = tmp_path / name
    path.write_text(cell.to_toml(), encoding="utf-8")
    return path


def test_a_log_from_another_layout_is_refused_naming_the_anchor(tmp_path):
    from hrc_localizer.learned.training import check_log_against_cell
    cell = synthetic.paper_cell()
    log = read_sensor_log(_log(tmp_path), cell)
    check_log_against_cell(log, cell)  # its own layout fits
    moved = replace(cell, anchors=tuple(Anchor(a.id, (a.position_m[0] + 1.5, a.position_m[1], a.position_m[2]))
                                        if a.id == "B" else a for a in cell.anchors))
    with pytest.raises(InputError, match="does not fit cell .* anchor B .*another anchor layout"):
        check_log_against_cell(log, moved)


def test_a_single_recording_validates_on_its_last_quarter_by_time(tmp_path):
    from hrc_localizer.learned import training as tr
    cell = synthetic.paper_cell()
    plan = tr.DataPlan(scenarios=(), train_seeds=(), val_seeds=(), logs=(str(_log(tmp_path, duration_s=40.0)),))
    data = tr.build_dataset(cell, plan)
    (train,), (val,) = data.train_runs, data.val_runs
    assert data.real_train == [True] and data.real_val == [True]
    # split by time: every training tick before every validation tick, with a gap of one window
    assert train.t_ns[-1] < val.t_ns[0] - 9 * 50_000_000
    assert len(val.t_ns) == pytest.approx(0.25 * (len(train.t_ns) + len(val.t_ns) + 10), abs=12)
    assert data.logs[0]["sha256"] and data.logs[0]["path"].endswith("rec.csv") and "validation" in data.logs[0]["role"]


def test_several_recordings_hold_out_the_last_one_and_weigh_against_simulation(tmp_path):
    from hrc_localizer.learned import training as tr
    cell = synthetic.paper_cell()
    logs = (str(_log(tmp_path, seed=1, name="a")), str(_log(tmp_path, seed=2, name="b")))
    plan = tr.DataPlan(scenarios=("synthetic",), train_seeds=(3, 4, 5), val_seeds=(6,), logs=logs, real_share=0.5)
    data = tr.build_dataset(cell, plan, simulate=lambda spec, s, seed: (synthetic.records(seed, 30.0), None))
    assert [r.name for r, real in zip(data.val_runs, data.real_val) if real] == ["log:b.csv"]
    assert [d["role"] for d in data.logs] == ["train", "validation"]
    w = tr.training_windows(data)
    real = np.asarray(data.real_train)[w.run]
    share = w.weights()[real].sum() / w.weights().sum()
    assert share == pytest.approx(0.5, abs=1e-6)       # one recording weighs as much as three simulated runs
    runs, source = tr.validation_runs(data)
    assert source == "held-out recordings" and [r.name for r in runs] == ["log:b.csv"]


def test_replays_follow_the_recordings_training_part_only(tmp_path):
    from hrc_localizer.learned import training as tr
    cell = synthetic.paper_cell()
    plan = tr.DataPlan(scenarios=(), train_seeds=(), val_seeds=(), logs=(str(_log(tmp_path, duration_s=40.0)),),
                       replay_seeds=(1,))
    data = tr.build_dataset(cell, plan)
    replay = next(r for r, real in zip(data.train_runs, data.real_train) if not real)
    assert replay.name.startswith("replay:rec.csv")
    log_train = data.train_runs[0]
    duration = lambda r: (r.t_ns[-1] - r.t_ns[0]) * 1e-9  # noqa: E731
    assert duration(replay) == pytest.approx(duration(log_train), abs=1.0)  # never the validation quarter


@pytest.mark.parametrize("argv, message", [
    (["--scenarios", ""], "--scenarios: unknown scenario(s) (none given)"),
    (["--threads", "0"], "--threads must be >= 1"),
    (["--stride", "0"], "--stride must be >= 1"),
    (["--replay", "-1"], "--replay must be >= 0"),
    (["--real-share", "0"], "--real-share must be between 0 and 1"),
    (["--scenarios", "none"], "--scenarios none needs at least one --log"),
])
def test_argument_errors_come_before_any_work(argv, message, capsys, tmp_path, monkeypatch):
    from hrc_localizer.learned import training as tr
    monkeypatch.setattr(tr, "build_dataset", lambda *a, **k: pytest.fail("work started before the arguments were checked"))
    rc = main(["train", "--cell", "scenarios/data/paper-lab.toml", "--out", str(tmp_path / "m.onnx"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.strip().count("\n") == 0


def test_a_directory_as_log_is_refused_before_any_simulation(capsys, tmp_path, monkeypatch):
    from hrc_localizer.learned import training as tr
    monkeypatch.setattr(tr, "simulate_run", lambda *a: pytest.fail("simulated before checking --log"))
    rc = main(["train", "--cell", "scenarios/data/paper-lab.toml", "--log", str(tmp_path), "--out", str(tmp_path / "m.onnx")])
    assert rc == 2 and "is a directory, not a CSV sensor log" in capsys.readouterr().err


def test_a_mismatched_log_is_refused_before_any_simulation(capsys, tmp_path, monkeypatch):
    from hrc_localizer.learned import training as tr
    monkeypatch.setattr(tr, "simulate_run", lambda *a: pytest.fail("simulated before checking --log"))
    cell = synthetic.paper_cell()
    moved = replace(cell, anchors=tuple(Anchor(a.id, (a.position_m[0], a.position_m[1] - 2.0, a.position_m[2]))
                                        for a in cell.anchors))
    rc = main(["train", "--cell", str(_cell_file(tmp_path, moved)), "--log", str(_log(tmp_path)),
               "--out", str(tmp_path / "m.onnx")])
    assert rc == 2 and "does not fit cell" in capsys.readouterr().err


@needs_torch
def test_training_on_recordings_alone_writes_a_manifest_naming_them(tmp_path, capsys):
    log = _log(tmp_path, duration_s=40.0)
    out = tmp_path / "own.onnx"
    rc = main(["train", "--cell", str(_cell_file(tmp_path, synthetic.paper_cell())), "--log", str(log),
               "--scenarios", "none", "--epochs", "2", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    m = json.loads(out.with_suffix(".json").read_text())
    assert m["training"]["scenarios"] == [] and m["training"]["logs"][0]["path"] == str(log.resolve())
    assert m["metrics"]["validation_source"] == "held-out recordings"
    assert m["metrics"]["train_windows_from_recordings"] == m["metrics"]["train_windows"]
    assert "held-out recordings" in capsys.readouterr().out
