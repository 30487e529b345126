"""MCAP recording of a cell run: the writer (`Recorder`) and a crash-tolerant reader (`iter_recording`).

Writer. One channel per topic (JSON + JSON Schema, see `topics`), registered on first use. Messages are
written in the order the pipeline consumed them (docs/architecture.md, Rules: log where data is consumed), with
`log_time` = consumption time on the loop clock and `publish_time` = the source's own time (rosbag2
convention). Metadata records: `cell` (key `toml`: the cell file text the run used), `run_spec` (keys
`version`, `json`: everything replay needs to rebuild the run, `spec.RunSpec`), `build` (package version,
model sha256s, source sha256), `session` and `clock` (`provenance`).
The MCAP writing itself runs in a child process (`mcap_writer`), fed in order through a pipe, so the loop
thread only encodes; in realtime and live runs it never waits for the writer (`Recorder`: a bounded queue,
log records dropped and a gap marker written when the writer falls too far behind). It uses LZ4 chunks of
`chunk_bytes` and `flush()` (mcap >= 1.5) at least every `flush_period_ns` of loop time: a run killed with SIGKILL leaves a file readable up to its last flush
(the writer sees its input end and keeps what arrived).
With `max_bytes` the recording rotates at a flush into parts `RUN.mcap`, `RUN-001.mcap`, ... each a
complete MCAP with its own metadata (plus `part`: index and first log time).

Reader. `iter_recording(path)` walks the records linearly (mcap's `StreamReader`, no index needed, CRCs
checked), in file order, across rotated parts; a truncated tail ends the iteration and sets `truncated`,
damaged data ends it and sets `corrupt` (where, what was read, what was lost). Plain
`mcap.reader.make_reader` also reads finished files; nothing here is needed to read a recording.
"""
from __future__ import annotations

import gc
import json
import os
import pickle
import signal
from collections import Counter, deque
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from hrc_localizer.errors import RecordingError
from hrc_localizer.runtime import mcap_writer as W
from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.mcap_writer import part_path


def part_paths(first: str | os.PathLike[str]) -> list[Path]:
    """The existing parts of a recording, in order, starting with `first`."""
    first = Path(first)
    out = [first]
    i = 1
    while part_path(first, i).exists():
        out.append(part_path(first, i))
        i += 1
    return out


# The writer's queue beyond the pipe: bounded, drained without waiting in lossy mode.
DRAIN_PERIOD_NS = 5_000_000    # loop time between two attempts to move queued bytes into the pipe
CLOSE_TIMEOUT_S = 30.0         # longest wait for the writer to take the rest and finish the file


class Recorder:
    """Writes one recording (possibly several rotated parts) through a writer process (`mcap_writer`).

    `write(topic, log_time_ns, publish_time_ns, msg)` with msg a dict (JSON-encoded here) or bytes already
    encoded; `tick(t_ns)` flushes (and rotates) when due, call it at tick boundaries; `close()` finishes.
    `add_metadata(name, record)` adds a metadata record (e.g. once the loop's clock is known).
    `sinks`: extra callables `(topic, log_time_ns, data)` (the live Foxglove view).

    The loop thread only buffers: the 1 kHz records packed in binary, dicts pickled (the writer encodes
    both to JSON), bytes as they are, appended as frames to a chunk; every `send_bytes` the chunk joins a
    queue, which goes into the pipe (non-blocking) as far as the pipe takes it then, and again at most every
    `DRAIN_PERIOD_NS` of log time while anything is queued. The queue is bounded by `buffer_bytes`:

    * `drop_when_full=True` (realtime and live runs: a deadline is at stake): the loop never waits for the
      writer. Once the queue holds more than `buffer_bytes`, log records are dropped, counted per topic,
      until, at a `tick` (a tick boundary), it has drained to half the bound; then a `/runtime/log_gap`
      message (`topics.log_gap_msg`) says what is missing, and recording resumes. Control frames are never
      dropped: topic registration (so a topic whose first messages were dropped is still registered before
      its first kept one), flushes, metadata, gap markers and close. A writer that failed ends the run at the next `tick` (a
      tick boundary) with its message.
    * otherwise (simulated runs, `replay --out`): a full queue waits for the writer (back-pressure): there
      is no deadline to miss, and a recording must not depend on the machine's load.

    Memory: at most `buffer_bytes` + one chunk + the pipe's 64 KiB, plus ~29 bytes per flush (one a
    second) while a writer is stalled. `dropped` counts every dropped record per topic, `gaps` lists the
    gap markers written.
    """

    send_bytes = 32 * 1024

    def __init__(self, path: str | os.PathLike[str], metadata: Mapping[str, Mapping[str, str]], *,
                 flush_period_ns: int = 1_000_000_000, max_bytes: int = 0, chunk_bytes: int = 256 * 1024,
                 buffer_bytes: int = 4 * 1024 * 1024, drop_when_full: bool = False,
                 sinks: tuple[Callable[..., None], ...] = ()) -> None:
        import subprocess
        import sys
        self.first = Path(path)
        self.first.parent.mkdir(parents=True, exist_ok=True)
        for old in part_paths(self.first)[1:]:  # stale parts of an earlier run must not be read as ours
            old.unlink()
        open(self.first, "wb").close()  # an unwritable path fails here, with the OSError, not in the writer
        self.flush_period_ns = int(flush_period_ns)
        self.buffer_bytes = int(buffer_bytes)
        self.drop_when_full = bool(drop_when_full)
        self.sinks = sinks
        self.dropped: Counter = Counter()
        self.gaps: list[dict] = []
        self._last_flush_ns: int | None = None
        self._topics: dict[str, int] = {}
        self._buf = bytearray()
        self._queue: deque[bytearray] = deque()
        self._queued = 0        # bytes in the queue not yet in the pipe
        self._head_sent = 0     # bytes of the queue's first chunk already in the pipe
        self._drained_ns = 0    # log time of the last drain attempt
        self._gap: dict | None = None  # the gap being dropped: counts and [first, last] log time per topic
        self._broken = False    # the pipe broke (the writer is gone): everything is dropped
        self._dropping = False  # either of the two: write() drops
        self._error: str | None = None
        self._closed = False
        # a writer the loop waits for (nothing dropped) yields the CPU fully; one that may drop keeps a share
        niceness = W.NICENESS if drop_when_full else W.YIELDING_NICENESS
        self._proc = subprocess.Popen([sys.executable, "-m", "hrc_localizer.runtime.mcap_writer", str(niceness)],
                                      stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        self._fd = self._proc.stdin.fileno()
        os.set_blocking(self._fd, False)
        opening = {"path": str(self.first), "metadata": {k: dict(v) for k, v in metadata.items()},
                   "chunk_bytes": int(chunk_bytes), "max_bytes": int(max_bytes)}
        self._frame(W.OPEN, 0, 0, 0, json.dumps(opening).encode())  # the writer flushes the metadata at once
        self._push()

    @property
    def pid(self) -> int:
        """The writer process's id."""
        return self._proc.pid

    @property
    def parts(self) -> list[Path]:
        return part_paths(self.first)

    # -- the queue to the writer ---------------------------------------------------------------------------
    def _frame(self, kind: int, index: int, log_time_ns: int, publish_time_ns: int, payload: bytes = b"") -> None:
        self._buf += W.FRAME.pack(kind, index, log_time_ns, publish_time_ns, len(payload))
        self._buf += payload

    def _push(self) -> None:
        """The current chunk joins the queue, the queue goes into the pipe as far as it takes it; then the
        bound: drop from now on (lossy) or wait for the writer."""
        if self._buf:
            self._queue.append(self._buf)
            self._queued += len(self._buf)
            self._buf = bytearray()
        self._drain()
        if self._queued > self.buffer_bytes and self._gap is None:
            if self.drop_when_full:
                self._gap = {"counts": Counter(), "spans": {}}
                self._dropping = True
            else:
                self._wait_for_writer(self.buffer_bytes, None)

    def _drain(self) -> None:
        """Move queued bytes into the pipe without waiting (a full pipe takes nothing more)."""
        q = self._queue
        try:
            while q:
                head = q[0]
                n = self._pipe_write(memoryview(head)[self._head_sent:])
                self._head_sent += n
                self._queued -= n
                if self._head_sent < len(head):
                    return
                q.popleft()
                self._head_sent = 0
        except BlockingIOError:
            return
        except OSError:  # the writer is gone (broken pipe)
            if not self.drop_when_full:
                raise RecordingError(self._failure()) from None
            self._broken = self._dropping = True
            q.clear()
            self._queued = self._head_sent = 0

    def _pipe_write(self, data: memoryview) -> int:
        """Write what the pipe takes now (non-blocking fd); BlockingIOError when it takes nothing."""
        return os.write(self._fd, data)

    def _wait_for_writer(self, limit: int, deadline: float | None) -> bool:
        """Drain until at most `limit` bytes are queued, waiting for the pipe; False when `deadline`
        (time.monotonic) passed first."""
        import select
        import time
        poll = select.poll()
        poll.register(self._fd, select.POLLOUT)
        while True:
            self._drain()
            if self._broken:
                raise RecordingError(self._failure())
            if self._queued <= limit:
                return True
            wait_ms = None if deadline is None else max(0, int((deadline - time.monotonic()) * 1000))
            if deadline is not None and wait_ms == 0:
                return False
            poll.poll(wait_ms)

    def _failure(self) -> str:
        """The writer's own account of its failure (read once: a later call says the same)."""
        if self._error is None:
            rc = self._proc.wait()
            err = self._proc.stderr.read().decode(errors="replace").strip()
            how = f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exit {rc}"
            self._error = f"the MCAP writer process stopped ({how}): {err or 'no message'}"
        return self._error

    # -- dropping --------------------------------------------------------------------------------------------
    def _drop(self, topic: str, log_time_ns: int) -> None:
        g = self._gap
        if g is None:  # the writer is gone: nothing reaches the file any more
            self.dropped[topic] += 1
            return
        # each topic's own span: a localizer tick's messages carry its request time and may be taken late,
        # so one topic's dropped records can be older than another's kept ones
        span = g["spans"].setdefault(topic, [log_time_ns, log_time_ns])
        span[0], span[1] = min(span[0], log_time_ns), max(span[1], log_time_ns)
        g["counts"][topic] += 1
        self.dropped[topic] += 1
        if log_time_ns - self._drained_ns >= DRAIN_PERIOD_NS:
            self._drained_ns = log_time_ns
            self._drain()

    def _resume(self, t_ns: int, force: bool = False) -> None:
        """The writer caught up (half the bound drained), or `force` (closing): write the gap marker, keep
        what follows."""
        g = self._gap
        if g is None or self._broken or (not force and self._queued > self.buffer_bytes // 2):
            return
        self._gap, self._dropping = None, False
        if not g["spans"]:  # the bound was crossed but nothing had to be dropped
            return
        first, last = min(a for a, _ in g["spans"].values()), max(b for _, b in g["spans"].values())
        msg = T.log_gap_msg(max(t_ns, last), first, last, g["counts"], self.buffer_bytes, g["spans"])
        self.gaps.append(msg)
        index = self._topics.get(T.LOG_GAP)
        if index is None:
            index = self._topic(T.LOG_GAP)
        data = T.encode(msg)
        self._frame(W.MESSAGE, index, msg["t_ns"], msg["t_ns"], data)
        for sink in self.sinks:
            sink(T.LOG_GAP, msg["t_ns"], data)

    # -- writing ---------------------------------------------------------------------------------------------
    def _topic(self, topic: str) -> int:
        index = self._topics[topic] = len(self._topics)
        name, schema = T.schema_for(topic)
        self._frame(W.TOPIC, index, 0, 0, json.dumps({"topic": topic, "schema_name": name,
                                                       "schema": json.dumps(schema)}).encode())
        return index

    def write(self, topic: str, log_time_ns: int, publish_time_ns: int, msg: Mapping[str, Any] | bytes | Any) -> None:
        """msg: a dict, JSON bytes, or a 1 kHz robot_bridge record (`topics.message_bytes`)."""
        index = self._topics.get(topic)
        if index is None:
            index = self._topic(topic)
        if self._dropping:
            self._drop(topic, log_time_ns)
            if self.sinks:  # the live view still sees everything
                payload = T.message_bytes(topic, msg)
                for sink in self.sinks:
                    sink(topic, int(log_time_ns), payload)
            return
        kind = W.MESSAGE
        if isinstance(msg, bytes):
            payload = msg
        elif self.sinks:  # the live view needs the JSON here
            payload = T.message_bytes(topic, msg)
        elif isinstance(msg, dict):  # e.g. the display scene: pickling is ~10x cheaper than JSON encoding
            kind, payload = W.PICKLED, pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
        else:  # a 1 kHz record: the writer process formats it (or, without a packed form, here)
            kind, payload = W.PACKED, T.pack_record(topic, msg)
            if payload is None:
                kind, payload = W.MESSAGE, T.message_bytes(topic, msg)
        buf = self._buf  # (the frame written inline: this runs three times a millisecond)
        buf += W.FRAME.pack(kind, index, log_time_ns, publish_time_ns, len(payload))
        buf += payload
        for sink in self.sinks:
            sink(topic, int(log_time_ns), payload)
        if len(buf) >= self.send_bytes:
            self._push()
        elif self._queue and log_time_ns - self._drained_ns >= DRAIN_PERIOD_NS:
            self._drained_ns = log_time_ns
            self._drain()

    def gap_summary(self) -> dict:
        """For the run summary: gap markers written, log records dropped (per topic and in all)."""
        return {"gaps": len(self.gaps), "dropped": dict(sorted(self.dropped.items())),
                "dropped_total": sum(self.dropped.values())}

    def add_metadata(self, name: str, record: Mapping[str, str]) -> None:
        """A metadata record written now (and into every later part); never dropped."""
        self._frame(W.METADATA, 0, 0, 0, json.dumps({"name": name, "metadata": dict(record)}).encode())
        self._push()

    def tick(self, t_ns: int) -> bool:
        """At a tick boundary: flush if `flush_period_ns` of loop time passed (the writer rotates the part
        when it is too big). Returns True when it flushed. Raises `RecordingError` once the writer failed."""
        if self._broken:
            raise RecordingError(self._failure())
        if self._queue:
            self._drained_ns = t_ns
            self._drain()
        if self._gap is not None:
            self._resume(t_ns)
        if self._last_flush_ns is None:
            self._last_flush_ns = t_ns
            return False
        if t_ns - self._last_flush_ns < self.flush_period_ns:
            return False
        self.flush(t_ns)
        self._last_flush_ns = t_ns
        return True

    def flush(self, t_ns: int = 0) -> None:
        self._frame(W.FLUSH, 0, int(t_ns), 0)
        self._push()

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> None:
        """Finish the recording: wait (at most `timeout_s`) for the writer to take the rest and finish the
        file. Raises `RecordingError` when it failed, or did not finish in time (it is then stopped and the
        file left unfinished: readable up to its last flush)."""
        import subprocess
        import time
        if self._closed:
            if self._error is not None:  # closing again says the same as the first time
                raise RecordingError(self._error)
            return
        self._closed = True
        if self._broken:
            raise RecordingError(self._failure())
        deadline = time.monotonic() + timeout_s
        if self._gap is not None:  # still dropping: the recording says so before it ends
            self._resume(0, force=True)  # (the marker is then dated at the last dropped record)
        self._frame(W.CLOSE, 0, 0, 0)
        self._queue.append(self._buf)
        self._queued += len(self._buf)
        self._buf = bytearray()
        done = self._wait_for_writer(0, deadline)
        if done:
            self._proc.stdin.close()
            try:
                self._proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                done = False
        if not done:
            self._proc.kill()
            self._proc.wait()
            self._queue.clear()
            self._proc.stdin.close()
            self._error = (f"the MCAP writer did not finish within {timeout_s:g} s ({self._queued} bytes still "
                           f"queued): {self.first} is unfinished, readable up to its last flush")
            raise RecordingError(self._error)
        if self._proc.returncode != 0:
            raise RecordingError(self._failure())
        self._proc.stderr.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- reading --------------------------------------------------------------------------------------------

@dataclass
class RecordingInfo:
    """What a linear read found: metadata (of the first part), parts read, whether it ended early, and the
    span of log times read (over every message, whatever the topic filter).

    truncated: the file ends before its footer (a killed run): everything up to the last flush was read.
    corrupt: why reading stopped at damaged data (a chunk failing its CRC, an undecodable record), where,
    and what was lost; "" when nothing was damaged. Data after damage is never used.
    """

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    parts: list[Path] = field(default_factory=list)
    truncated: bool = False
    truncation_detail: str = ""
    corrupt: str = ""
    messages: int = 0
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None

    def cell_toml(self) -> str:
        try:
            return self.metadata["cell"]["toml"]
        except KeyError:
            raise ValueError("recording has no 'cell' metadata (key 'toml')") from None

    def run_spec(self):
        """The recording's `RunSpec` (`InputError` when it has none or of an unknown version)."""
        from hrc_localizer.runtime.spec import RunSpec
        return RunSpec.from_metadata(self.metadata, source=str(self.parts[0]) if self.parts else "<recording>")

    def span(self) -> str:
        """The log times read, as text."""
        if self.first_log_time_ns is None:
            return "no messages"
        return f"log time {self.first_log_time_ns / 1e9:.3f} to {self.last_log_time_ns / 1e9:.3f} s"


def iter_recording(path: str | os.PathLike[str], info: RecordingInfo | None = None,
                   topics: set[str] | None = None, validate_crcs: bool = True) -> Iterator[tuple[str, int, int, bytes]]:
    """(topic, log_time_ns, publish_time_ns, data) of every message, in file order, across parts.
    `info` (optional) is filled with metadata, parts, truncation, corruption and the span read.

    CRCs are checked (chunks and the data section; `validate_crcs=False` skips that). A truncated tail
    (end of file before the footer) ends the iteration quietly; damaged data ends it too and is described in `info.corrupt` (callers decide
    whether a partial read is usable). A file that is empty or not MCAP at all is an `InputError`."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader
    from hrc_localizer.errors import InputError

    info = info if info is not None else RecordingInfo()
    parts = part_paths(path)
    for k, part in enumerate(parts):
        info.parts.append(part)
        channels: dict[int, str] = {}
        size = part.stat().st_size
        if size == 0:
            raise InputError("empty file (0 bytes): not an MCAP recording", file=part)
        with open(part, "rb") as f:
            it = StreamReader(f, validate_crcs=validate_crcs).records
            started = False  # the magic and a first record were read
            while True:
                try:
                    rec = next(it)
                except StopIteration:
                    break
                except Exception as exc:  # noqa: BLE001 - sorted below: no MCAP, a truncated tail, damage
                    if not started and k == 0:  # (a later part cut at its start is a truncation)
                        what = "nothing after its start" if isinstance(exc, EndOfFile) else "no readable MCAP start"
                        raise InputError(f"not an MCAP recording ({what} in its {size} bytes)", file=part) from None
                    if isinstance(exc, EndOfFile):
                        info.truncated = True
                        info.truncation_detail = f"{part.name}: ends at byte {f.tell()} before its footer (unfinished)"
                        break
                    later = f" and {len(parts) - k - 1} later part(s)" if k + 1 < len(parts) else ""
                    info.corrupt = (f"{part.name}: {type(exc).__name__}: {' '.join(str(exc).split())[:160]} "
                                    f"(reading stopped near byte {f.tell()} of {size}; read {info.span()}; "
                                    f"lost the rest of this part{later})")
                    return
                started = True
                if isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    if topic is None:
                        continue
                    t = rec.log_time
                    if info.first_log_time_ns is None:
                        info.first_log_time_ns = t
                    info.last_log_time_ns = t if info.last_log_time_ns is None else max(info.last_log_time_ns, t)
                    if topics is None or topic in topics:
                        info.messages += 1
                        yield topic, t, rec.publish_time, rec.data
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Metadata) and k == 0:
                    info.metadata[rec.name] = dict(rec.metadata)
        if info.truncated:
            return


def read_messages(path: str | os.PathLike[str], topics: set[str] | None = None, validate_crcs: bool = True,
                  info: RecordingInfo | None = None) -> tuple[RecordingInfo, list[tuple[str, int, int, dict]]]:
    """All (topic, log_time, publish_time, decoded JSON) messages in file order plus the `RecordingInfo`."""
    info = info if info is not None else RecordingInfo()
    with cyclic_gc_paused():
        out = [(tp, lt, pt, json.loads(d)) for tp, lt, pt, d in iter_recording(path, info, topics, validate_crcs)]
    return info, out


@contextmanager
def cyclic_gc_paused():
    """The cyclic garbage collector paused. Decoding makes hundreds of thousands of small containers that
    stay alive (none in a cycle), and each of them counts towards the collector's next pass over everything
    alive: paused, the 183 600 messages of `run`'s overview plot (60 s) decode in 1.2 s instead of 2.3 s.
    Nothing is lost: what is unreachable is still freed by reference counting."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def recording_loss(info: RecordingInfo) -> str | None:
    """One line on what a read that filled `info` did not reach (None: it read everything): how far it got,
    how long the recording is when its summary says so (a truncated file has none), and why it stopped
    (the truncation, or the damage)."""
    if not (info.truncated or info.corrupt):
        return None
    from mcap.reader import make_reader
    read_s = 0.0 if info.last_log_time_ns is None else info.last_log_time_ns * 1e-9
    total = ""
    try:
        with open(info.parts[-1], "rb") as f:
            end_s = make_reader(f).get_summary().statistics.message_end_time * 1e-9
        total = f" of {end_s:.3f} s in {info.parts[-1].name}"
    except Exception:  # noqa: BLE001 - no readable summary (a truncated file has none): length unknown
        pass
    why = info.corrupt or info.truncation_detail.rstrip(": ")
    return f"read up to log time {read_s:.3f} s{total}; the rest is lost ({why})"


def read_recording_as_log(path: str | os.PathLike[str], cell, info: RecordingInfo | None = None,
                          validate_crcs: bool = True):
    """A recording as a `SensorLog` for `locate`/`evaluate`: the parsed sensor records exactly as the
    runtime consumed them (`/sensors/*`, receive times) and `/truth/hand` when present. `info`, when given,
    is filled: a truncated or damaged recording is read up to its last flush or its damage, and
    `recording_loss(info)` says what was lost (the caller reports it); a recording gap
    (`/runtime/log_gap`) is a stretch without data, as an outage would be."""
    from firmware_io.records import BaroSample, ImuSample, RangeFrame, TruthSample
    from hrc_localizer.errors import InputError
    from hrc_localizer.sensor_log import SensorLog

    wanted = set(T.SENSOR_TOPICS) | {T.TRUTH}
    try:
        info, msgs = read_messages(path, wanted, validate_crcs, info)
    except InputError:
        raise
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read MCAP recording: {exc}", file=path) from None
    records = []
    for topic, _lt, _pt, m in msgs:
        records.append(TruthSample(int(m["t_ns"]), tuple(m["p_m"])) if topic == T.TRUTH else T.record_from_msg(topic, m))
    # the CSV pipeline expects non-decreasing time; consumption order already is, keep it stable
    records.sort(key=lambda r: r.t_ns)
    ids = set(cell.anchor_ids)
    seen = {a for r in records if isinstance(r, RangeFrame) for a in r.ranges_m}
    if not seen & ids:
        raise InputError("recording has no UWB ranges of this cell's anchors", file=path)
    return SensorLog(path=str(path), records=tuple(records), anchor_ids=tuple(a for a in cell.anchor_ids if a in seen),
                     ignored_columns=tuple(sorted(seen - ids)),
                     has_tag_baro=any(isinstance(r, BaroSample) and r.location == "tag" for r in records),
                     has_base_baro=any(isinstance(r, BaroSample) and r.location == "base" for r in records),
                     has_imu=any(isinstance(r, ImuSample) for r in records))
