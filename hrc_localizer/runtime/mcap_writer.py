"""The recording's writer process: MCAP parts written from a stream of frames on stdin.

`Recorder` (recording.py) runs this module as a child process (`python -m hrc_localizer.runtime.mcap_writer`)
so that MCAP bookkeeping, LZ4 chunk compression and file I/O run on the second core, off the loop thread.
The loop thread only appends messages to a byte buffer and writes it into the pipe: the 1 kHz records
packed in binary and message dicts pickled (formatting floats as JSON text is the expensive part, and it
happens here), other messages already encoded. The
pipe keeps the order, so the file order is still the order the pipeline consumed and produced data (what
`replay` relies on).

Frames: a header `FRAME` (kind u8, topic index u16, log_time i64, publish_time i64, payload length u32)
followed by the payload.

    OPEN     payload: JSON {"path", "metadata", "chunk_bytes", "max_bytes"}; the first frame
    TOPIC    payload: JSON {"topic", "schema_name", "schema"}; registers topic index (in order 0, 1, ...)
    MESSAGE  payload: the message bytes of that topic
    PACKED   payload: a 1 kHz record packed by `topics.pack_record`; written as `topics.packed_json` of it
    PICKLED  payload: a pickled message dict (plain types); written as `topics.encode` of it
    FLUSH    flush the MCAP writer (then rotate when the part reached max_bytes; log_time = the loop time)
    CLOSE    finish the file and exit 0
    METADATA payload: JSON {"name", "metadata"}: a metadata record, written now and into every later part

End of input without CLOSE (the runtime process died, e.g. SIGKILL): the data received so far is flushed
and the file is left unfinished, as a killed in-process writer would leave it: readable up to there
(`iter_recording` reports it truncated). SIGINT/SIGTERM are ignored: the runtime decides when to close.
Failures go to stderr and exit status 1; the runtime sees a broken pipe and reports them.
"""
from __future__ import annotations

import json
import os
import pickle
import signal
import struct
import sys
from pathlib import Path
from typing import BinaryIO

FRAME = struct.Struct("<BHqqI")
OPEN, TOPIC, MESSAGE, FLUSH, CLOSE, PACKED, PICKLED, METADATA = range(8)


def part_path(first: Path, index: int) -> Path:
    """Path of rotated part `index` (0 is the first file itself)."""
    return first if index == 0 else first.with_name(f"{first.stem}-{index:03d}{first.suffix}")


class McapParts:
    """One recording as MCAP parts: channels registered per part on first use, rotation at a flush."""

    def __init__(self, path: str, metadata: dict[str, dict[str, str]], chunk_bytes: int, max_bytes: int) -> None:
        self.first = Path(path)
        self.metadata = metadata
        self.chunk_bytes, self.max_bytes = int(chunk_bytes), int(max_bytes)
        self.topics: list[tuple[str, str, str]] = []  # (topic, schema name, schema JSON) by topic index
        self.parts = 0
        self._open(None)

    def _open(self, first_log_time: int | None) -> None:
        from mcap.writer import CompressionType, Writer
        self._f = open(part_path(self.first, self.parts), "wb")
        # chunk CRCs (the default) and the data section's CRC: a damaged index between chunks is found too
        self._w = Writer(self._f, chunk_size=self.chunk_bytes, compression=CompressionType.LZ4, enable_data_crcs=True)
        self._w.start(profile="", library="hrc-localizer runtime")
        for name, data in self.metadata.items():
            self._w.add_metadata(name, data)
        self._w.add_metadata("part", {"index": str(self.parts),
                                      "first_log_time_ns": "" if first_log_time is None else str(first_log_time)})
        self._channels: dict[int, int] = {}
        self._schemas: dict[str, int] = {}
        self.parts += 1
        self._w.flush()

    def _channel(self, index: int) -> int:
        ch = self._channels.get(index)
        if ch is None:
            topic, schema_name, schema = self.topics[index]
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._schemas[schema_name] = self._w.register_schema(schema_name, "jsonschema", schema.encode())
            ch = self._channels[index] = self._w.register_channel(topic, "json", sid)
        return ch

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record in this part now, and in every part opened after it."""
        self.metadata[name] = data
        self._w.add_metadata(name, data)

    def message(self, index: int, log_time_ns: int, publish_time_ns: int, data: bytes) -> None:
        self._w.add_message(self._channel(index), log_time_ns, data, publish_time_ns)

    def flush(self, t_ns: int) -> None:
        self._w.flush()
        if self.max_bytes and self._f.tell() >= self.max_bytes:
            self.close()
            self._open(t_ns)

    def close(self) -> None:
        if not self._f.closed:
            self._w.finish()
            self._f.close()

    def abandon(self) -> None:
        """Input ended without CLOSE: keep what arrived, leave the file unfinished."""
        if not self._f.closed:
            self._w.flush()
            self._f.close()


def serve(inp: BinaryIO) -> int:
    """Read frames from `inp` until CLOSE (0) or end of input (0, file left unfinished)."""
    from hrc_localizer.runtime.topics import encode, packed_json
    parts: McapParts | None = None
    while True:
        head = inp.read(FRAME.size)
        if len(head) < FRAME.size:
            if parts is not None:
                parts.abandon()
            return 0
        kind, index, log_time, publish_time, n = FRAME.unpack(head)
        payload = inp.read(n) if n else b""
        if len(payload) < n:
            if parts is not None:
                parts.abandon()
            return 0
        if kind == MESSAGE:
            parts.message(index, log_time, publish_time, payload)
        elif kind == PACKED:
            parts.message(index, log_time, publish_time, packed_json(parts.topics[index][0], payload))
        elif kind == PICKLED:
            parts.message(index, log_time, publish_time, encode(pickle.loads(payload)))
        elif kind == TOPIC:
            t = json.loads(payload)
            parts.topics.append((t["topic"], t["schema_name"], t["schema"]))
        elif kind == FLUSH:
            parts.flush(log_time)
        elif kind == METADATA:
            m = json.loads(payload)
            parts.add_metadata(m["name"], m["metadata"])
        elif kind == OPEN:
            o = json.loads(payload)
            parts = McapParts(o["path"], o["metadata"], o["chunk_bytes"], o["max_bytes"])
        elif kind == CLOSE:
            parts.close()
            return 0
        else:
            raise ValueError(f"unknown frame kind {kind}")


# The writer yields the CPU to the loop and the localizer when they compete for it (2 cores, 3 processes):
# the safety path goes first. A realtime run records anything it drops as a gap, so its writer keeps a
# share of a contended CPU (NICENESS). A simulated run's loop waits for the writer when its queue is full
# (back-pressure: nothing is lost), so that writer yields all it can (YIELDING_NICENESS, the recorder's
# argument). Measured on the 60 s demo (2 vCPUs): nice 10 took the localizer tick p99 from 8.2-8.4 ms to
# 6.6-7.5 ms (15 Dec 2026); with the loop on a CPU of its own (`timing.pin_loop_cpu`), nice 19 instead of
# 10 took it from 3.8-3.9 ms to 1.5-1.9 ms (24 Dec 2026, 3 runs each), the loop's speed unchanged.
NICENESS = 10
YIELDING_NICENESS = 19


def main(argv: list[str]) -> int:
    """argv: [niceness] (default NICENESS)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if hasattr(os, "nice"):
        os.nice(int(argv[0]) if argv else NICENESS)
    try:
        return serve(sys.stdin.buffer)
    except Exception as exc:  # noqa: BLE001 - reported to the runtime through stderr and the exit status
        print(f"mcap writer: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
