"""A stalled MCAP writer must not stop or delay safety monitoring: the writer process is SIGSTOPped for 2 s
during a 6 s `--realtime` run. The monitor keeps ticking (the loop trace's tick times), the recording
drops log records with the exact counts in a `/runtime/log_gap` marker, and replay says where.

Robust on a loaded machine: it asserts on the trace and on counts, never on wall-clock durations. The
SIGSTOP/SIGCONT instants are only mapped onto loop time (through the recording's `clock` record) to
find which ticks ran while the writer was stopped."""
from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np

import hrc_localizer.runtime.recording as recording
from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.provenance import CLOCK_RECORD
from hrc_localizer.runtime.recording import RecordingInfo, iter_recording
from hrc_localizer.runtime.replay import replay
from hrc_localizer.runtime.session import RunOptions, run

from tests.runtime.conftest import run_cli

STALL_S = 2.0
LONGEST_FOREIGN_SKIP_MS = 250  # a skip this long inside the stall would be the loop waiting for the writer
BUFFER = 256 * 1024  # ~0.6 s of a run's ~0.45 MB/s: a 2 s stall overflows it (the default 4 MiB would not)
MS = 1_000_000


def test_a_stopped_writer_neither_stops_nor_delays_the_monitor_and_the_gap_is_recorded(monkeypatch, tmp_path, capsys):
    started, recorders, window = threading.Event(), [], {}

    class Watched(recording.Recorder):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            recorders.append(self)

        def add_metadata(self, name, record):
            super().add_metadata(name, record)
            if name == CLOCK_RECORD:  # the loop's clock exists: the loop starts now
                started.set()

    def stall_the_writer():
        started.wait()
        time.sleep(0.5)
        pid = recorders[0].pid
        window["stop"] = time.monotonic_ns()
        os.kill(pid, signal.SIGSTOP)
        try:
            time.sleep(STALL_S)
        finally:
            window["cont"] = time.monotonic_ns()
            os.kill(pid, signal.SIGCONT)

    monkeypatch.setattr(recording, "Recorder", Watched)
    staller = threading.Thread(target=stall_the_writer, daemon=True)
    staller.start()
    out, traces = tmp_path / "rt.mcap", []
    summary, _ = run(RunOptions(scenario="task1", duration_s=6, realtime=True, out=str(out), plot=False,
                                params=RuntimeParams(record_buffer_bytes=BUFFER)), note=lambda *_: None,
                     trace_out=traces)
    staller.join()
    trace = traces[0]
    ticks = np.array(trace.t_ns)

    info = RecordingInfo()
    counts: dict[str, int] = {}
    gaps = []
    for topic, _lt, _pt, data in iter_recording(out, info):
        counts[topic] = counts.get(topic, 0) + 1
        if topic == T.LOG_GAP:
            gaps.append(json.loads(data))
    assert not info.truncated and not info.corrupt

    # the writer was stopped while the loop ran: map the stall onto loop time
    zero = int(info.metadata[CLOCK_RECORD]["log_time_zero_monotonic_ns"])
    stop_ns, cont_ns = window["stop"] - zero, window["cont"] - zero
    assert 0 < stop_ns < cont_ns < ticks[-1]

    # the monitor ticked on schedule through the stall: its deadlines in the stall window are in the trace.
    # A loop that waits for the writer skips one stretch as long as the stall minus what the queue absorbs
    # (~1.3 s here; before the fix 1.88 s, 6 % of the window ran). A loaded shared VM also skips, logging
    # or not: 1-30 ms, and now and then 101 ms (seen in and out of the window, 3-12 % of a run's
    # deadlines). So: no skip inside the window near the stall's length, and most deadlines ran.
    due = np.arange(-(-stop_ns // MS), cont_ns // MS + 1) * MS
    ran = np.isin(due, ticks)
    skips = [(int(a), int(b - a) // MS) for a, b in zip(ticks[:-1], ticks[1:]) if b - a > MS]
    in_window = [ms for a, ms in skips if stop_ns <= a <= cont_ns]
    why = f"{ran.sum()} of {len(due)} deadlines ran while the writer was stopped; skips (loop ns, ms): {skips}"
    assert max(in_window, default=0) < LONGEST_FOREIGN_SKIP_MS, why
    assert ran.mean() >= 0.75, why
    assert summary["recording_gaps"]["gaps"] == len(gaps) >= 1

    # the gap is in the recording with the right counts: recorded + dropped = produced, per topic
    dropped = summary["recording_gaps"]["dropped"]
    assert sum(sum(g["dropped"].values()) for g in gaps) == summary["recording_gaps"]["dropped_total"]
    for topic in (T.JOINT_STATE, T.SEPARATION, T.SCALE):
        assert counts[topic] + dropped[topic] == len(ticks), topic
    assert counts[T.ESTIMATE] + dropped.get(T.ESTIMATE, 0) == len(trace.est_t_ns)
    # ... and it covers the stall: the monitor ticks inside it are the dropped joint states
    # (the joint states' own span: the envelope also holds late-taken localizer messages with older log
    # times, whose joint states were kept)
    g = next(g for g in gaps if g["spans_ns"][T.JOINT_STATE][0] <= cont_ns and g["spans_ns"][T.JOINT_STATE][1] >= stop_ns)
    first_js, last_js = g["spans_ns"][T.JOINT_STATE]
    assert g["first_dropped_ns"] <= first_js <= last_js <= g["last_dropped_ns"]
    inside = int(((ticks >= first_js) & (ticks <= last_js)).sum())
    assert abs(inside - g["dropped"][T.JOINT_STATE]) <= 1  # (the cut may fall inside a tick)

    # replay says where, compares what it can, and does not fail on the gap
    res = replay(out)
    assert res.ok and res.gaps == gaps and sum(res.unchecked.values()) > 0
    assert res.compared[T.SCALE] > 0 and res.mismatched[T.SCALE] == 0
    assert run_cli("replay", out, "--check") == 0
    text = capsys.readouterr().out
    assert f"recording gap: log records from {gaps[0]['first_dropped_ns'] / 1e9:.3f} s" in text
    assert "replay check: PASS up to the first recording gap" in text
    t_in_gap = (first_js + last_js) / 2e9
    assert run_cli("replay", out, "--at", t_in_gap, "--plot", tmp_path / "at.png") == 0
    assert "NOT RECORDED" in capsys.readouterr().out
