"""Shared recordings for the runtime tests: each is made once per session, in-process, seeded."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from hrc_localizer.cli import main


def run_cli(*args) -> int:
    return main([str(a) for a in args])


def copy_recording(src, dst, keep=lambda topic, lt: True, insert=None, metadata=None):
    """Copy a recording message by message (with `metadata(original)` instead of its metadata, when given);
    `keep(topic, lt)` says which messages to keep, `insert(topic, lt)` may return messages to write before
    one. Returns the original's messages."""
    from hrc_localizer.runtime.recording import Recorder, RecordingInfo, iter_recording
    info = RecordingInfo()
    msgs = list(iter_recording(src, info))
    with Recorder(dst, metadata(info.metadata) if metadata else info.metadata) as w:
        for topic, lt, pt, data in msgs:
            for extra in (insert(topic, lt) if insert else ()):
                w.write(*extra)
            if keep(topic, lt):
                w.write(topic, lt, pt, data)
    return msgs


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


@pytest.fixture(scope="session")
def golden_rerun(tmp_path_factory) -> Path:
    """The golden recording's run (tests/runtime/golden.py) made now, in this process."""
    from tests.runtime import golden
    return golden.make(tmp_path_factory.mktemp("golden") / "rerun.mcap")
