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
                   "sensor health", "truth", "integrity at"):
        assert needle in out, needle
    pytest.importorskip("matplotlib")
    assert png.exists() and png.stat().st_size > 10_000


def test_the_incident_view_names_failed_and_widening_checks():
    from hrc_localizer.runtime.incident import _integrity_line
    msg = {"t_ns": 5_000_000_000, "status": "degraded", "reason": "x", "checks": {
        "volume": {"status": "ok", "value": 0.1, "limit": 3.0, "unit": "sd"},
        "innovation": {"status": "degraded", "value": 40.0, "limit": 25.0, "unit": "chi2"},
        "height_fit": {"status": "ok", "value": -0.44, "limit": 0.75, "unit": "m", "z_var_add_m2": 0.1036,
                       "reason": "z variance widened"}}}
    line = _integrity_line(msg)
    assert line.startswith("integrity at 5.000 s: degraded")
    assert "failed: innovation 40.000 chi2 (limit 25.000, degraded)" in line and "volume" not in line
    assert "widened: height_fit z sd +0.322 m (z variance widened)" in line
    msg["checks"] = {"volume": msg["checks"]["volume"]}
    assert _integrity_line(dict(msg, status="ok")).endswith("ok; every check passed")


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


def test_locate_and_evaluate_read_a_recording(task2_run, tmp_path, capsys):
    """A recording is a sensor log too: `locate` re-localises its /sensors/* with the cell it ran with,
    `evaluate` scores against its /truth/hand; the offline wls track matches the run's own accuracy."""
    import json

    from mcap.reader import make_reader
    rec, _ = task2_run
    with open(rec, "rb") as f:
        cell_toml = next(m for m in make_reader(f).iter_metadata() if m.name == "cell").metadata["toml"]
    cell, est = tmp_path / "cell.toml", tmp_path / "est.csv"
    cell.write_text(cell_toml)
    assert run_cli("locate", rec, "--cell", cell, "--method", "wls", "--out", est) == 0
    capsys.readouterr()
    assert run_cli("evaluate", est, "--truth", rec, "--json") == 0
    m = json.loads(capsys.readouterr().out)
    assert m["n_scored"] > 0.9 * m["n_ticks"] and 0.03 < m["rmse_3d_m"] < 0.25
