"""Shared recordings for the runtime tests: each is made once per session, in-process, seeded."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from hrc_localizer.cli import main


def run_cli(*args) -> int:
    return main([str(a) for a in args])


@pytest.fixture(scope="session")
def task2_run(tmp_path_factory) -> tuple[Path, dict]:
    """task2, seed 1, first 8 s, recommended estimator: (recording, summary)."""
    d = tmp_path_factory.mktemp("task2")
    rec, summ = d / "r.mcap", d / "s.json"
    assert run_cli("run", "--scenario", "task2", "--seed", 1, "--duration", 8, "--out", rec, "--summary", summ,
                   "--no-plot") == 0
    return rec, json.loads(summ.read_text())


@pytest.fixture(scope="session")
def task1_fault_run(tmp_path_factory) -> tuple[Path, dict]:
    """task1 (the arm works in front of the robot), tag port silent from 4 s to 6 s."""
    d = tmp_path_factory.mktemp("task1fault")
    rec, summ = d / "r.mcap", d / "s.json"
    assert run_cli("run", "--scenario", "task1", "--seed", 1, "--duration", 7, "--fault", "tag:4-6", "--out", rec,
                   "--summary", summ, "--no-plot", "--no-scene") == 0
    return rec, json.loads(summ.read_text())
