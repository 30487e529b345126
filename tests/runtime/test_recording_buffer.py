"""The recorder's bounded queue to its writer: in a realtime run it never waits, drops log records (counted
per topic) when the bound is reached, keeps every control frame, and writes a gap marker when the writer
catches up; a simulated run waits instead and loses nothing; closing is bounded."""
from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest

from hrc_localizer.errors import InputError
from hrc_localizer.runtime import mcap_writer as W
from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.recording import Recorder, RecordingError, RecordingInfo, iter_recording

BOUND = 64 * 1024
PAYLOAD = b'{"t_ns":0,"x":"' + b"y" * 180 + b'"}'  # ~200 bytes, like a 1 kHz record
MS = 1_000_000


class FakePipeRecorder(Recorder):
    """A recorder whose pipe is a byte list the test opens and closes (`blocked`); the real writer
    process gets nothing and ends at close with an untouched file."""

    def __init__(self, *args, **kwargs) -> None:
        self.blocked, self.stream = False, bytearray()
        super().__init__(*args, **kwargs)

    def _pipe_write(self, data: memoryview) -> int:
        if self.blocked:
            raise BlockingIOError
        self.stream += data
        return len(data)


def frames(stream: bytes) -> list[tuple[int, int, int, bytes]]:
    """(kind, index, log_time_ns, payload) of every frame the recorder sent."""
    out, i = [], 0
    while i < len(stream):
        kind, index, log_time, _pub, n = W.FRAME.unpack_from(stream, i)
        i += W.FRAME.size
        out.append((kind, index, log_time, bytes(stream[i:i + n])))
        i += n
    assert i == len(stream), "the stream ends inside a frame"
    return out


def wait_for(condition, limit_s: float = 60.0) -> None:
    """Wait (not a timing assertion) until `condition()` holds."""
    import time
    deadline = time.monotonic() + limit_s
    while not condition():
        assert time.monotonic() < deadline, "gave up waiting"
        time.sleep(0.01)


def has_messages(path: Path) -> bool:
    """Whether the (possibly half-written) recording at `path` already holds a readable message."""
    try:
        return any(True for _ in iter_recording(path, RecordingInfo()))
    except InputError:  # not even the file's start written yet
        return False


def topics_of(fr) -> dict[int, str]:
    return {idx: json.loads(p)["topic"] for kind, idx, _t, p in fr if kind == W.TOPIC}


def one_ms(rec: Recorder, t: int) -> None:
    """What a loop millisecond writes (three 1 kHz messages), and its tick."""
    for topic in (T.JOINT_STATE, T.SEPARATION, T.SCALE):
        rec.write(topic, t, t, PAYLOAD)
    rec.tick(t)


def test_a_stalled_writer_costs_log_records_never_a_wait_and_the_gap_is_marked(tmp_path):
    rec = FakePipeRecorder(tmp_path / "r.mcap", {"m": {"k": "v"}}, buffer_bytes=BOUND, drop_when_full=True,
                           flush_period_ns=100 * MS)
    t = 0
    for _ in range(20):  # the writer keeps up
        t += MS
        one_ms(rec, t)
    rec.blocked = True  # the writer stops reading
    for _ in range(400):  # ~240 KB: far beyond the bound; write() must return every time
        t += MS
        one_ms(rec, t)
        if t == 300 * MS:
            rec.write("/raw/late", t, t, PAYLOAD)  # a topic first seen while dropping
            # a localizer tick taken late: its messages carry the request time, before the drop began
            rec.write(T.ESTIMATE, 5 * MS, 5 * MS, PAYLOAD)
    assert rec.dropped[T.JOINT_STATE] > 0 and rec.gaps == []
    assert rec._queued <= BOUND + Recorder.send_bytes  # the bound holds (plus the chunk that crossed it)
    stalled_until = t
    rec.blocked = False
    for _ in range(10):  # the writer catches up; the next tick boundary writes the marker
        t += MS
        one_ms(rec, t)
        rec.write("/raw/late", t, t, PAYLOAD)
    rec.close()

    fr = frames(rec.stream)
    names = topics_of(fr)
    msgs = [(names[i], lt) for kind, i, lt, _p in fr if kind == W.MESSAGE]
    assert [k for k, *_ in fr][0] == W.OPEN and fr[-1][0] == W.CLOSE
    assert sum(1 for k, *_ in fr if k == W.FLUSH) >= 4  # one per 100 ms of loop time, also while dropping
    (gap,) = rec.gaps
    marker = [json.loads(p) for kind, i, _t, p in fr if kind == W.MESSAGE and names[i] == T.LOG_GAP]
    assert marker == [gap]
    # the counts are exactly what is missing from the stream, per topic
    for topic in (T.JOINT_STATE, T.SEPARATION, T.SCALE, "/raw/late"):
        written = sum(1 for tp, _ in msgs if tp == topic)
        produced = 430 if topic != "/raw/late" else 11
        assert written + gap["dropped"][topic] == produced, topic
    assert gap["dropped_total"] == sum(rec.dropped.values()) == sum(gap["dropped"].values())
    # no record of a topic logged inside that topic's span was kept; the envelope is the spans' union and
    # holds kept records of other topics (the late estimate's span is 5 ms, long before the joint states')
    spans = gap["spans_ns"]
    for topic, (first, last) in spans.items():
        assert not [lt for tp, lt in msgs if tp == topic and first <= lt <= last], topic
    assert spans[T.ESTIMATE] == [5 * MS, 5 * MS] and spans[T.JOINT_STATE][0] > 20 * MS
    assert gap["first_dropped_ns"] == min(a for a, _ in spans.values()) == 5 * MS
    assert gap["last_dropped_ns"] == max(b for _, b in spans.values()) >= stalled_until
    assert gap["t_ns"] >= gap["last_dropped_ns"]
    assert T.gap_topics_at(gap, 10 * MS) == [] and T.JOINT_STATE in T.gap_topics_at(gap, spans[T.JOINT_STATE][0])
    # the topic first seen while dropping is registered before its first kept message
    i_late = next(i for i, n in names.items() if n == "/raw/late")
    order = [(k, i) for k, i, *_ in fr if i == i_late and k in (W.TOPIC, W.MESSAGE)]
    assert order[0] == (W.TOPIC, i_late) and (W.MESSAGE, i_late) in order
    assert rec.gap_summary() == {"gaps": 1, "dropped": dict(sorted(rec.dropped.items())),
                                 "dropped_total": gap["dropped_total"]}


def test_still_dropping_at_close_the_recording_says_so(tmp_path):
    rec = FakePipeRecorder(tmp_path / "r.mcap", {}, buffer_bytes=BOUND, drop_when_full=True)
    rec.blocked = True
    for k in range(1, 500):
        one_ms(rec, k * MS)
    assert rec.dropped
    rec.blocked = False
    rec.close()
    fr = frames(rec.stream)
    names = topics_of(fr)
    assert [names[i] for k, i, _t, _p in fr if k == W.MESSAGE][-1] == T.LOG_GAP and fr[-1][0] == W.CLOSE
    assert rec.gaps[0]["last_dropped_ns"] == 499 * MS


def test_a_simulated_run_waits_for_the_writer_and_loses_nothing(tmp_path):
    rec = FakePipeRecorder(tmp_path / "r.mcap", {}, buffer_bytes=BOUND, drop_when_full=False)
    refusals = {"left": 50}

    def slow_pipe(data):
        if refusals["left"]:  # the writer takes nothing for a while, then everything
            refusals["left"] -= 1
            raise BlockingIOError
        rec.stream.extend(data)
        return len(data)
    rec._pipe_write = slow_pipe
    for k in range(1, 600):
        one_ms(rec, k * MS)
    rec.close()
    fr = frames(rec.stream)
    assert sum(1 for k, *_ in fr if k == W.MESSAGE) == 3 * 599 and not rec.dropped and not rec.gaps
    assert refusals["left"] == 0  # it did have to wait


def test_a_real_stalled_writer_gives_a_readable_recording_with_its_gap(tmp_path):
    path = tmp_path / "r.mcap"
    rec = Recorder(path, {"m": {"k": "v"}}, buffer_bytes=BOUND, drop_when_full=True, flush_period_ns=50 * MS)
    t = 0
    for _ in range(100):
        t += MS
        one_ms(rec, t)
    os.kill(rec.pid, signal.SIGSTOP)
    try:
        for _ in range(2000):  # ~1.2 MB: the pipe (64 KiB) and the bound fill, the rest is dropped
            t += MS
            one_ms(rec, t)
    finally:
        os.kill(rec.pid, signal.SIGCONT)
    assert rec.dropped
    # the writer runs again: the queue drains at the next ticks, then the marker goes out
    for _ in range(200):
        t += MS
        one_ms(rec, t)
        if rec.gaps:
            break
    for _ in range(10):
        t += MS
        one_ms(rec, t)
    rec.close()
    info = RecordingInfo()
    msgs = list(iter_recording(path, info))
    assert not info.truncated and not info.corrupt
    (gap,) = [json.loads(d) for tp, _lt, _pt, d in msgs if tp == T.LOG_GAP]
    for topic in (T.JOINT_STATE, T.SEPARATION, T.SCALE):
        assert sum(1 for tp, *_ in msgs if tp == topic) + gap["dropped"][topic] == t // MS


def test_closing_a_stalled_writer_is_bounded_and_says_the_file_is_unfinished(tmp_path):
    path = tmp_path / "r.mcap"
    rec = Recorder(path, {}, buffer_bytes=4 * BOUND, drop_when_full=True, flush_period_ns=10 * MS)
    for k in range(1, 50):
        one_ms(rec, k * MS)
    rec.flush(50 * MS)
    # the writer has written the first flush's messages (not only the file's header: the writer runs niced
    # and, on a loaded machine, can be stopped between the two)
    wait_for(lambda: has_messages(path))
    os.kill(rec.pid, signal.SIGSTOP)
    for k in range(50, 1000):
        one_ms(rec, k * MS)
    with pytest.raises(RecordingError, match="did not finish within 0.5 s.*unfinished, readable up to its last flush"):
        rec.close(timeout_s=0.5)
    assert rec._proc.poll() is not None  # the writer was stopped, not left behind
    info = RecordingInfo()
    assert list(iter_recording(path, info)) and info.truncated  # what was flushed before the stall is there


def test_a_writer_that_dies_in_a_realtime_run_ends_it_at_a_tick_boundary_with_the_reason(tmp_path):
    rec = Recorder(tmp_path / "r.mcap", {}, buffer_bytes=BOUND, drop_when_full=True)
    os.kill(rec.pid, signal.SIGKILL)
    rec._proc.wait()
    for k in range(1, 400):  # writes never raise: the loop's tick goes on
        for topic in (T.JOINT_STATE, T.SEPARATION, T.SCALE):
            rec.write(topic, k * MS, k * MS, PAYLOAD)
    assert rec.dropped[T.SCALE] > 0
    with pytest.raises(RecordingError, match="killed by SIGKILL"):
        rec.tick(400 * MS)
    with pytest.raises(RecordingError, match="killed by SIGKILL"):  # the same reason again, not "no message"
        rec.close()


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs Linux's /dev/full")
def test_a_full_disk_is_reported_with_its_reason():
    rec = Recorder("/dev/full", {"m": {"k": "v"}})
    with pytest.raises(RecordingError, match="No space left on device"):
        for k in range(1, 100_000):  # a simulated run: the first write after the writer died raises
            one_ms(rec, k * MS)
    with pytest.raises(RecordingError, match="No space left on device"):  # and so does closing, after it
        rec.close()


def test_metadata_added_later_is_in_the_recording(tmp_path):
    path = tmp_path / "r.mcap"
    with Recorder(path, {"first": {"a": "1"}}) as rec:
        rec.write(T.SCALE, 0, 0, PAYLOAD)
        rec.add_metadata("clock", {"log_time_zero_utc_ns": "123"})
        rec.write(T.SCALE, MS, MS, PAYLOAD)
    info = RecordingInfo()
    assert len(list(iter_recording(path, info))) == 2
    assert info.metadata["first"] == {"a": "1"} and info.metadata["clock"] == {"log_time_zero_utc_ns": "123"}


def test_reading_a_recording_pauses_the_cyclic_collector_and_restores_it(tmp_path):
    import gc

    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime.recording import read_messages
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    for enabled in (True, False):
        (gc.enable if enabled else gc.disable)()
        try:
            with pytest.raises(InputError):
                read_messages(bad)
            assert gc.isenabled() is enabled
        finally:
            gc.enable()
