"""Command-line behaviour of run/replay and the incident view."""
from __future__ import annotations

import pytest

from tests.runtime.conftest import run_cli


def test_incident_view_prints_what_was_known_and_plots(task2_run, tmp_path, capsys):
    rec, _ = task2_run
    png = tmp_path / "at.png"
    assert run_cli("replay", rec, "--at", 5.0, "--plot", png) == 0
    out = capsys.readouterr().out
    for needle in ("/sensors/uwb", "age", "estimate at", "covariance", "S_p", "speed scale", "reason",
                   "sensor health", "truth"):
        assert needle in out, needle
    pytest.importorskip("matplotlib")
    assert png.exists() and png.stat().st_size > 10_000


def test_foxglove_without_the_sdk_is_a_clear_error(tmp_path, capsys):
    try:
        import foxglove  # noqa: F401
        pytest.skip("foxglove-sdk is installed here")
    except ImportError:
        pass
    assert run_cli("run", "--scenario", "task2", "--foxglove", "--out", tmp_path / "r.mcap") == 2
    assert "foxglove-sdk is not installed" in capsys.readouterr().err


@pytest.mark.parametrize("args, needle", [
    (("run", "--scenario", "task9", "--out", "x.mcap"), "unknown scenario"),
    (("run", "--scenario", "task2", "--fault", "tag:9-3", "--out", "x.mcap"), "START < END"),
    (("replay", "missing.mcap"), "no such recording"),
])
def test_bad_input_is_one_line(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_cli(*args) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_replay_of_a_file_that_is_not_a_recording(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap at all")
    assert run_cli("replay", bad, "--check") == 2
