"""Golden replay: `replay --check` reproduces a fresh recording, a SIGKILL-truncated one and a rotated one,
and fails on a recording whose outputs were altered."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from hrc_localizer.runtime.recording import Recorder, RecordingInfo, iter_recording, part_paths
from hrc_localizer.runtime.replay import replay

from tests.runtime.conftest import copy_recording, run_cli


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


# --- what a check covers, and recordings it cannot use -------------------------------------------------

def test_a_recording_gap_is_reported_and_checked_up_to(task2_run, tmp_path, capsys):
    from hrc_localizer.runtime import topics as T
    rec, _ = task2_run
    lo, hi = 3_000_000_000, 4_000_000_000
    cut = tmp_path / "gap.mcap"
    dropped: dict[str, int] = {}

    def keep(topic, lt):
        if lo <= lt <= hi:
            dropped[topic] = dropped.get(topic, 0) + 1
            return False
        return True
    marker_written = []

    def insert(topic, lt):  # the marker goes where the recorder would write it: after the dropped stretch
        if lt > hi and not marker_written:
            marker_written.append(T.log_gap_msg(lt, lo, hi, dropped, 1 << 20))
            return [(T.LOG_GAP, lt, lt, marker_written[0])]
        return []
    copy_recording(rec, cut, keep, insert)
    res = replay(cut)
    assert res.ok and res.gaps == marker_written and res.gaps[0]["dropped"] == dropped
    assert res.ticks["monitor"] == 3000 and res.compared["/safety/scale"] == 3000  # everything before the gap
    assert res.unchecked["/safety/scale"] == 8000 - 3000 - dropped["/safety/scale"]
    assert run_cli("replay", cut, "--check") == 0
    out = capsys.readouterr().out
    assert "recording gap: log records from 3.000 s to 4.000 s were not recorded" in out
    assert "the 4.999 s after it" in out and "replay check: PASS up to the first recording gap at 3.000 s" in out
    assert run_cli("replay", cut, "--at", 3.5, "--plot", tmp_path / "p.png") == 0
    out = capsys.readouterr().out
    assert "NOT RECORDED: t = 3.500 s is inside a recording gap (3.000 to 4.000 s" in out
    assert run_cli("replay", cut, "--at", 2.5, "--plot", tmp_path / "p.png") == 0
    assert "NOT RECORDED" not in capsys.readouterr().out


def _record_spans(path, kind):
    """(start, end) byte offsets of the top-level records of type `kind` (mcap.records) in a file."""
    from mcap.stream_reader import StreamReader
    spans, start = [], 8  # after the magic
    with open(path, "rb") as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, kind):
                spans.append((start, f.tell()))
            start = f.tell()
    return spans


def _flipped(src, dst, kind):
    """`src` with one bit flipped in the middle of its middle record of type `kind`."""
    a, b = (spans := _record_spans(src, kind))[len(spans) // 2]
    data = bytearray(src.read_bytes())
    data[(a + b) // 2] ^= 0x10
    dst.write_bytes(data)
    return dst


def test_a_flipped_byte_in_a_chunk_fails_the_check_and_says_what_was_read_and_lost(task2_run, tmp_path, capsys):
    from mcap.records import Chunk
    from hrc_localizer.cell import parse_cell
    from hrc_localizer.runtime.recording import read_recording_as_log, recording_loss
    rec, _ = task2_run
    bad = _flipped(rec, tmp_path / "flipped.mcap", Chunk)
    res = replay(bad)
    # (a CRC mismatch, or the LZ4 decoder's own error when the bit lands in a frame header)
    assert not res.ok and re.search("CRCValidationError|LZ4F_decompress", res.damaged)
    assert "lost the rest of this part" in res.damaged
    assert 0 < res.compared["/safety/scale"] < 8000  # what came before the damage was compared
    assert run_cli("replay", bad, "--check") == 1
    out = capsys.readouterr().out
    assert "recording DAMAGED" in out and "read log time 0.000 to" in out and out.rstrip().endswith("FAIL")
    # reading sensor data (locate, evaluate) uses what precedes the damage and says what was lost
    cell = parse_cell(res.info.metadata["cell"]["toml"])
    info = RecordingInfo()
    log = read_recording_as_log(bad, cell, info=info)
    assert max(r.t_ns for r in log.records) <= info.last_log_time_ns < 8_000_000_000
    assert "the rest is lost (flipped.mcap: " in recording_loss(info)


def test_a_flipped_byte_between_chunks_is_found_by_the_data_section_crc(task2_run, tmp_path):
    from mcap.records import MessageIndex
    rec, _ = task2_run
    bad = _flipped(rec, tmp_path / "flipped-index.mcap", MessageIndex)
    res = replay(bad)
    # every message was intact and compared; the file is still not what was written
    assert res.compared["/safety/scale"] == 8000 and res.mismatched["/safety/scale"] == 0
    assert not res.ok and "DataEnd" in res.damaged


@pytest.mark.parametrize("at", [100.0, -1.0])
def test_at_outside_the_recording_is_a_one_line_error(task2_run, at, capsys):
    rec, _ = task2_run
    assert run_cli("replay", rec, "--at", at) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert ("after the last data read" if at > 0 else "before the recording starts") in err
    assert "log time 0.000 to 7.999 s" in err


@pytest.mark.parametrize("content, needle", [(b"", "empty file (0 bytes)"),
                                             (b"not mcap at all\n", "not an MCAP recording")])
@pytest.mark.parametrize("mode", ["--at", "--check"])
def test_empty_or_foreign_files_are_one_line_errors(tmp_path, capsys, content, needle, mode):
    f = tmp_path / "x.mcap"
    f.write_bytes(content)
    assert run_cli("replay", f, *([mode, 1.0] if mode == "--at" else [mode])) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err


def test_check_of_a_metadata_only_recording_is_an_error_not_a_pass(task2_run, tmp_path, capsys):
    rec, _ = task2_run
    info = RecordingInfo()
    next(iter_recording(rec, info))
    empty = tmp_path / "meta.mcap"
    with Recorder(empty, info.metadata):
        pass
    assert run_cli("replay", empty, "--check") == 2
    captured = capsys.readouterr()
    assert "PASS" not in captured.out and "no messages (metadata only)" in captured.err
    assert run_cli("replay", empty, "--at", 1.0) == 2
    assert "no messages" in capsys.readouterr().err


def test_out_over_the_recording_itself_is_refused_and_leaves_it_alone(task2_run, tmp_path, capsys):
    import shutil
    rec, _ = task2_run
    mine = tmp_path / "mine.mcap"
    shutil.copy(rec, mine)
    before = mine.read_bytes()
    assert run_cli("replay", mine, "--out", mine) == 2
    assert "--out would overwrite the recording being replayed" in capsys.readouterr().err
    assert run_cli("replay", mine, "--out", tmp_path / "." / "mine.mcap") == 2  # the same file, spelled otherwise
    assert mine.read_bytes() == before


def test_replay_reports_progress(task2_run):
    rec, _ = task2_run
    notes: list[str] = []
    assert replay(rec, note=notes.append, progress_every_ns=2_000_000_000).ok
    assert notes == [f"replay: {t} s of 8 s" for t in (2, 4, 6)]
