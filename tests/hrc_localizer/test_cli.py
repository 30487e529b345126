"""CLI through `hrc_localizer.cli.main([...])`: locate, evaluate, calibrate and --help."""
from __future__ import annotations

import json

import numpy as np
import pytest

from hrc_localizer.cell import load_cell
from hrc_localizer.cli import _subcommand_modules, main
from hrc_localizer.estimate_csv import HEADER, read_estimates
from hrc_localizer.sensor_log import write_sensor_log
from tests.hrc_localizer import synth as S

PAPER_CELL = S.PAPER_CELL_TOML
OFFSETS = {"A": -0.21, "B": -0.34, "C": 0.17, "D": 0.28}
TRAJ = S.Harmonic((0.0, 0.0, 1.0), (1.5, 1.2, 0.3), (23.0, 31.0, 17.0), (0.3, 1.1, 0.0))


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "cell.toml").write_text(PAPER_CELL)
    recs = S.generate(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=40.0, seed=11, range_sd_m=0.05, nlos_prob=0.05,
                                                             outlier_prob=0.005, baro_sd_pa=1.0, offsets_m=OFFSETS))
    write_sensor_log(d / "log.csv", recs, anchor_ids=list(S.PAPER_ANCHORS), comments=["synthetic, offsets injected"])
    clean = S.generate(S.PAPER_ANCHORS, TRAJ, S.SynthConfig(duration_s=10.0, seed=12, range_sd_m=0.05, baro_sd_pa=1.0))
    write_sensor_log(d / "clean.csv", clean, anchor_ids=list(S.PAPER_ANCHORS))
    return d


@pytest.mark.parametrize("method", [None, "sgl", "wls", "lskf", "robust-ekf"])
def test_locate_writes_interfaces_header(method, workdir, capsys):
    out = workdir / f"est-{method}.csv"
    rc = main(["locate", str(workdir / "clean.csv"), "--cell", str(workdir / "cell.toml"),
               *(["--method", method] if method else []), "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[: len(HEADER)] == HEADER
    assert len(lines) - 1 == 201  # 10 s at 20 Hz, both ends
    track = read_estimates(out)
    assert set(track.status) <= {"ok", "degraded", "lost"}
    assert np.sum(track.status == "ok") > 150
    if method is None:
        assert "robust-ekf" in captured.err  # says which estimator it used


def test_locate_runs_the_integrity_checks_unless_told_not_to(workdir, tmp_path, capsys):
    """Every range frozen from 5 s on: the robust EKF alone holds a still tag there and calls it ok; the
    integrity checks (as in the runtime) say otherwise, with the reason; --no-integrity writes the
    estimator's own output."""
    from hrc_localizer import faults as F
    from hrc_localizer.sensor_log import read_sensor_log
    cell = load_cell(workdir / "cell.toml")
    records = F.inject(read_sensor_log(workdir / "clean.csv", cell).records, F.FrozenRanges(), 5.0)
    write_sensor_log(tmp_path / "stuck.csv", records, anchor_ids=list(S.PAPER_ANCHORS))
    statuses = {}
    for flag in ([], ["--no-integrity"]):
        out = tmp_path / f"est{len(flag)}.csv"
        assert main(["locate", str(tmp_path / "stuck.csv"), "--cell", str(workdir / "cell.toml"), "--method",
                     "robust-ekf", *flag, "--out", str(out)]) == 0
        track = read_estimates(out)
        statuses[bool(flag)] = [str(w) for w in track.status[track.t_ns > 6e9]]
        err = capsys.readouterr().err
        assert ("integrity: ranges frozen" in err) is not bool(flag)
    assert statuses[True].count("ok") == len(statuses[True])  # the estimator alone: ok throughout
    assert statuses[False].count("ok") == 0                   # the checks: none ok while frozen


def test_locate_rate_option(workdir, capsys):
    out = workdir / "est-10hz.csv"
    assert main(["locate", str(workdir / "clean.csv"), "--cell", str(workdir / "cell.toml"), "--method", "wls",
                 "--rate-hz", "10", "--out", str(out)]) == 0
    t = read_estimates(out).t_ns
    assert np.allclose(np.diff(t), 1e8)


def test_evaluate_json_keys(workdir, capsys):
    out = workdir / "est-eval.csv"
    assert main(["locate", str(workdir / "clean.csv"), "--cell", str(workdir / "cell.toml"), "--method", "robust-ekf",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(out), "--truth", str(workdir / "clean.csv"), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    for key in ["rmse_3d_m", "rmse_x_m", "rmse_y_m", "rmse_z_m", "median_m", "iqr_m", "p95_m", "p99_m", "max_m",
                "frac_over_0_3m", "coverage_95"]:
        assert key in m and isinstance(m[key], float)
    assert 0.0 <= m["coverage_95"] <= 1.0
    assert m["rmse_3d_m"] < 0.15
    # the text form prints the same numbers
    assert main(["evaluate", str(out), "--truth", str(workdir / "clean.csv")]) == 0
    text = capsys.readouterr().out
    assert f"{m['rmse_3d_m']:.3f}" in text and "coverage" in text


def test_calibrate_recovers_injected_offsets(workdir, capsys):
    out = workdir / "cal.toml"
    rc = main(["calibrate", str(workdir / "log.csv"), "--cell", str(workdir / "cell.toml"), "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    cal = load_cell(out)
    for a in cal.anchors:
        assert a.range_offset_m == pytest.approx(OFFSETS[a.id], abs=0.01)
        assert a.range_offset_sd_m is not None and 0.0 < a.range_offset_sd_m < 0.02
        assert a.range_sd_m == pytest.approx(0.05, rel=0.3)
    assert [a.position_m for a in cal.anchors] == [a.position_m for a in load_cell(workdir / "cell.toml").anchors]
    # the calibrated cell makes the estimate better
    for name, cell in (("uncal", workdir / "cell.toml"), ("cal", out)):
        assert main(["locate", str(workdir / "log.csv"), "--cell", str(cell), "--method", "wls",
                     "--out", str(workdir / f"est-{name}.csv")]) == 0
        assert main(["evaluate", str(workdir / f"est-{name}.csv"), "--truth", str(workdir / "log.csv"), "--json"]) == 0
    outs = [json.loads(l) for l in capsys.readouterr().out.splitlines() if l.startswith("{")]
    assert outs[1]["median_m"] < 0.5 * outs[0]["median_m"]


SUBCOMMANDS = sorted(m.COMMAND for m in _subcommand_modules())


def test_required_subcommands_exist():
    assert {"locate", "evaluate", "calibrate"} <= set(SUBCOMMANDS)


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_help_exits_zero(sub, capsys):
    with pytest.raises(SystemExit) as exc:
        main([sub, "--help"])
    assert exc.value.code == 0
    assert "usage" in capsys.readouterr().out.lower()


def test_top_level_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(s in out for s in ("locate", "evaluate", "calibrate"))


def test_locate_help_lists_methods(capsys):
    with pytest.raises(SystemExit):
        main(["locate", "--help"])
    out = capsys.readouterr().out
    for m in ["sgl", "wls", "lskf", "robust-ekf"]:
        assert m in out
