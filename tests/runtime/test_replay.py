"""Golden replay: `replay --check` reproduces a fresh recording, a SIGKILL-truncated one and a rotated one,
and fails on a recording whose outputs were altered."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from hrc_localizer.runtime.recording import Recorder, RecordingInfo, iter_recording, part_paths
from hrc_localizer.runtime.replay import replay

from tests.runtime.conftest import run_cli


def test_replay_check_passes_on_a_fresh_recording(task2_run, capsys):
    rec, _ = task2_run
    assert run_cli("replay", rec, "--check") == 0
    out = capsys.readouterr().out
    assert "replay check: PASS" in out
    res = replay(rec)
    assert res.ok and res.ticks["monitor"] == 8000 and res.ticks["localizer"] == 160
    for topic in ("/localizer/estimate", "/safety/separation", "/safety/scale", "/sensors/uwb"):
        assert res.compared[topic] > 0 and res.mismatched[topic] == 0
    # deterministic stages are bit-identical even when a learned model allows a tolerance
    assert res.exact["/sensors/uwb"] == res.compared["/sensors/uwb"]


def test_replay_detects_an_altered_output(task2_run, tmp_path):
    rec, _ = task2_run
    info = RecordingInfo()
    msgs = list(iter_recording(rec, info))
    bad = tmp_path / "bad.mcap"
    w = Recorder(bad, info.metadata)
    altered = False
    for topic, lt, pt, data in msgs:
        if topic == "/safety/scale" and not altered and lt > 5_000_000_000:
            m = json.loads(data)
            m["scale"] = 0.5 if m["scale"] != 0.5 else 0.25
            data, altered = json.dumps(m).encode(), True
        w.write(topic, lt, pt, data)
    w.close()
    res = replay(bad)
    assert altered and not res.ok and res.mismatched["/safety/scale"] == 1
    assert run_cli("replay", bad, "--check") == 1


def test_replay_of_a_sigkilled_run(tmp_path):
    rec = tmp_path / "killed.mcap"
    cmd = [sys.executable, "-c", "import sys; from hrc_localizer.cli import main; sys.exit(main(sys.argv[1:]))", "run", "--scenario", "task1", "--duration", "40",
           "--out", str(rec), "--no-plot"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # wait (not a timing assertion) until a few flushes reached the disk, then kill without warning
        while proc.poll() is None and (not rec.exists() or rec.stat().st_size < 2_000_000):
            time.sleep(0.05)
        assert proc.poll() is None, "the run finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    res = replay(rec)
    assert res.info.truncated
    assert res.ok, res.report()
    assert res.ticks["monitor"] > 1000 and res.compared["/safety/scale"] > 1000


def test_rotated_recording_replays_across_parts(tmp_path):
    rec = tmp_path / "rot.mcap"
    assert run_cli("run", "--scenario", "arm1", "--duration", 4, "--max-bytes", 100_000, "--out", rec,
                   "--no-plot", "--no-scene") == 0
    parts = part_paths(rec)
    assert len(parts) >= 3
    res = replay(rec)
    assert res.ok and res.ticks["monitor"] == 4000 and len(res.info.parts) == len(parts)


def test_replay_out_writes_a_recording_that_checks(task2_run, tmp_path):
    rec, _ = task2_run
    out = tmp_path / "again.mcap"
    assert replay(rec, str(out)).ok
    assert replay(out).ok


def test_a_failed_writer_process_is_a_clear_error(tmp_path):
    from hrc_localizer.runtime.recording import RecordingError
    w = Recorder(tmp_path / "w.mcap", {"cell": {"toml": ""}})
    w.write("/safety/scale", 1, 1, {"t_ns": 1, "scale": 1.0, "reason": "clear"})
    w.flush(1)
    w._proc.kill()
    w._proc.wait()
    with pytest.raises(RecordingError, match="MCAP writer process stopped"):
        for t in range(2000):  # the pipe takes a few writes before it reports the reader gone
            w.write("/safety/scale", t, t, b'{"t_ns":0,"scale":1.0,"reason":"clear"}' * 20)
        w.close()


def test_the_localizer_process_reproduces_the_inline_stage_exactly(tmp_path):
    # `run` computes the localizer in its own process (ahead of time); replay runs the same stage inline:
    # with a deterministic estimator every output must be bit-identical
    rec = tmp_path / "wls.mcap"
    assert run_cli("run", "--scenario", "task3", "--method", "wls", "--duration", 3, "--out", rec, "--no-plot") == 0
    res = replay(rec)
    assert res.ok and res.tolerance == 0.0, res.report()
    assert res.ticks["localizer"] == 60 and res.ticks["monitor"] == 3000
    assert all(res.exact[t] == n for t, n in res.compared.items()), res.report()
