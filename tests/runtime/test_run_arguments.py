"""`run` refuses what it cannot do, in one line, before any work: fault windows that name no port or never
end, a cell without [robot], --log or --live without a cell."""
from __future__ import annotations

import pytest

from hrc_localizer.cli import EXIT_BAD_INPUT, main
from tests.hrc_localizer import synth as S


@pytest.mark.parametrize("fault, why", [
    ("Tag:1-2", r"no simulated port 'Tag' \(ports: tag, base\)"),
    ("tag:1-inf", r"both finite"),
    ("tag:2-1", r"START < END"),
    ("tag1-2", r"PORT:START_S-END_S"),
])
def test_a_fault_that_injects_nothing_is_an_error(fault, why, tmp_path, capsys):
    code = main(["run", "--scenario", "task1", "--duration", "1", "--fault", fault, "--out", str(tmp_path / "r.mcap")])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and len(err.strip().splitlines()) == 1
    assert __import__("re").search(why, err), err
    assert not (tmp_path / "r.mcap").exists()


@pytest.mark.parametrize("how", [["--scenario", "task1"], ["--log", "LOG"]])
def test_a_cell_without_robot_is_refused(how, tmp_path, capsys):
    cell = tmp_path / "cell.toml"
    cell.write_text(S.PAPER_CELL_TOML)
    log = tmp_path / "log.csv"
    log.write_text("t_s,range_A,range_B,range_C,range_D\n0.0,3.5,3.6,3.7,3.8\n")
    args = [str(log) if a == "LOG" else a for a in how]
    assert main(["run", *args, "--cell", str(cell), "--out", str(tmp_path / "r.mcap")]) == EXIT_BAD_INPUT
    assert "no [robot] table" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--log", "--live"])
def test_log_and_live_need_a_cell(flag, tmp_path, capsys):
    args = [flag, str(tmp_path / "log.csv")] if flag == "--log" else [flag]
    assert main(["run", *args, "--out", str(tmp_path / "r.mcap")]) == EXIT_BAD_INPUT
    assert "needs --cell" in capsys.readouterr().err


def test_run_help_names_every_scenario():
    import re

    import scenarios
    from hrc_localizer.cli.run import SCENARIO_HELP
    named = set(re.findall(r"[a-z][a-z0-9-]*[0-9a-z]", SCENARIO_HELP))
    assert set(scenarios.list_scenarios()) <= named, set(scenarios.list_scenarios()) - named


@pytest.mark.skipif(not __import__("os").path.exists("/dev/full"), reason="needs /dev/full (Linux) to fill a disk")
def test_a_full_disk_is_reported_as_a_failed_recording_not_an_internal_error(capsys):
    from hrc_localizer.cli import EXIT_RECORDING
    code = main(["run", "--scenario", "task1", "--duration", "1", "--no-plot", "--out", "/dev/full"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_RECORDING, err
    assert "recording failed" in err[-1] and "No space left on device" in err[-1] and "internal" not in err[-1]


def test_z_d_along_the_normal_runs_with_a_warning_that_it_is_not_safe(tmp_path, capsys):
    """Its campaign found a violation (docs/campaign-evidence/nearfield-10k-zd-normal-v2): a run still
    works, for study, and says so first."""
    code = main(["run", "--scenario", "lunge", "--duration", "0.5", "--z-d-along", "normal", "--no-plot",
                 "--out", str(tmp_path / "r.mcap")])
    err = capsys.readouterr().err.splitlines()
    assert code == 0 and err[0].startswith("WARNING: --z-d-along normal is not safe for use")
