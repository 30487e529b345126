"""The golden near-field recording, tests/data/golden/lunge-recommended.mcap (what run it is:
tests/runtime/golden.py), replayed from the stored file with today's code.

A recording holds a run's spec, its inputs and its outputs; a change that alters what the golden run
computes fails one of these tests:
* today's pipeline on the stored inputs (`replay`, `replay --check` semantics) must reproduce every stored
  output: the deterministic stages (parsers, front end, the robot's joint states) bit for bit, everything
  downstream of the Geo-LSTM within the estimator's stated tolerance (1e-5 m and relative: ONNX Runtime does
  not promise bit-exact results across builds; on this machine every message is bit-identical, and the
  report says how many are);
* a run made today must have the stored spec (a parameter default, the cell, the estimator or its model
  changed) and the stored inputs (the simulator changed), byte for byte;
* a change of a monitor parameter through the spec makes the replay fail (proof that the comparison can).

Regenerate with `python -m tests.runtime.golden --write` only for a deliberate behaviour change, and name
that change in the commit message (golden.py says when regenerating is legitimate)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from hrc_localizer.methods import LEARNED_TOLERANCE_M
from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.compare import compare_recordings
from hrc_localizer.runtime.recording import RecordingInfo, iter_recording
from hrc_localizer.runtime.replay import replay
from hrc_localizer.runtime.spec import canonical_json
from tests.runtime import golden
from tests.runtime.conftest import copy_recording

REGENERATE = "deliberate? then `python -m tests.runtime.golden --write`, named in the commit message"
INPUT_TOPICS = (T.RAW_PREFIX + "tag", T.RAW_PREFIX + "base", T.TRUTH)
MONITOR_TICKS, LOCALIZER_TICKS = 7000, 140  # 7 s at 1 kHz and 20 Hz
REAL_GOLDEN = golden.GOLDEN


def _metadata(path) -> dict:
    info = RecordingInfo()
    next(iter_recording(path, info))  # the metadata precede the first message
    return info.metadata


def test_the_golden_recording_is_small_and_whole():
    assert golden.GOLDEN.stat().st_size <= golden.MAX_BYTES
    info = RecordingInfo()
    topics = {topic for topic, *_ in iter_recording(golden.GOLDEN, info)}
    assert not info.truncated and not info.corrupt and T.LOG_GAP not in topics
    assert {*INPUT_TOPICS, T.ESTIMATE, T.SEPARATION, T.SCALE, T.JOINT_STATE} <= topics
    assert not any(t.startswith("/viz/") for t in topics)  # recorded without the display topics


def test_replaying_the_golden_recording_reproduces_every_output():
    res = replay(golden.GOLDEN)
    assert res.ok, res.report() + "\n" + REGENERATE
    assert res.ticks["monitor"] == MONITOR_TICKS and res.ticks["localizer"] == LOCALIZER_TICKS
    assert res.tolerance == LEARNED_TOLERANCE_M  # the recommended estimator fuses the Geo-LSTM
    assert {T.ESTIMATE, T.STATUS, T.SEPARATION, T.SCALE, T.JOINT_STATE, *T.SENSOR_TOPICS} <= set(res.compared)
    for topic in (*T.SENSOR_TOPICS, T.JOINT_STATE):  # upstream of the learned stage, or integer-exact
        assert res.exact[topic] == res.compared[topic], res.report()


def _with_spec(metadata: dict, section: str, key: str, value) -> dict:
    spec = json.loads(metadata["run_spec"]["json"])
    assert spec[section][key] != value
    spec[section][key] = value
    return {**metadata, "run_spec": {**metadata["run_spec"], "json": canonical_json(spec)}}


@pytest.mark.parametrize("section, key, value, topic", [
    ("monitor", "resume_hold_ns", 250_000_000, T.SCALE),  # the arm resumes 50 ms later
    ("ssm", "c_m", 0.2 + 1e-4, T.SEPARATION),             # S_p 0.1 mm larger: 10x the learned tolerance
], ids=["monitor-resume-hold", "ssm-intrusion-distance"])
def test_a_changed_monitor_parameter_fails_the_golden_replay(tmp_path, section, key, value, topic):
    changed = tmp_path / "changed.mcap"
    copy_recording(golden.GOLDEN, changed, metadata=lambda m: _with_spec(m, section, key, value))
    res = replay(changed)
    assert not res.ok and res.mismatched[topic] > 0, res.report()


def test_a_run_made_today_has_the_golden_spec_and_inputs(golden_rerun):
    stored, today = golden.portable_spec(_metadata(golden.GOLDEN)), golden.portable_spec(_metadata(golden_rerun))
    assert today["cell"] == stored["cell"], "the run's cell changed; " + REGENERATE
    keys = stored["run_spec"].keys() | today["run_spec"].keys()
    changed = sorted(k for k in keys if stored["run_spec"].get(k) != today["run_spec"].get(k))
    assert not changed, f"the run spec changed in {changed}; " + REGENERATE
    diff = compare_recordings(golden.GOLDEN, golden_rerun, INPUT_TOPICS)
    assert diff.identical and diff.compared > 0, diff.report() + "\nthe simulator changed; " + REGENERATE


def test_writing_refuses_a_recording_over_the_size_limit(tmp_path, monkeypatch, capsys):
    target = tmp_path / "golden" / golden.GOLDEN.name
    monkeypatch.setattr(golden, "GOLDEN", target)
    monkeypatch.setattr(golden, "MAX_BYTES", 1000)
    monkeypatch.setattr(golden, "make", lambda out: Path(shutil.copyfile(REAL_GOLDEN, out)))
    assert golden.main(["--write"]) == 1
    assert "more than the 1000 allowed: not written" in capsys.readouterr().out and not target.exists()
