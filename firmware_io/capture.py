"""Raw capture: every chunk of bytes a port delivered, with its receive time, so replay re-parses bit for bit.

A `CaptureRecord` is what a source's reader thread produces (receive time `t_ns`, port name, per-port
chunk sequence number `seq`, the bytes). Feeding the same records, in the same order and with the same
chunk boundaries and times, through a fresh parser reproduces every record and every parse error.

Capture file format (little-endian), written by `CaptureWriter`:

    magic   8 bytes  b"HRCCAP\\x00\\x01"
    then per record:
    t_ns    int64    receive time, ns
    seq     uint32   per-port chunk counter (starts at 0; wraps at 2^32)
    plen    uint16   length of the port name
    dlen    uint32   number of data bytes
    port    plen bytes, UTF-8
    data    dlen bytes

A file cut short by a crash reads up to its last complete record (the tail is reported, not fatal).
Any file that does not start with the magic is taken as plain raw bytes of one port (what `cat
/dev/ttyUSB0 > f.bin` gives): it is replayed in 4096-byte chunks with t_ns = 0.
"""
from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterable, Iterator

from firmware_io.errors import ParseError

MAGIC = b"HRCCAP\x00\x01"
_HEAD = struct.Struct("<qIHI")
RAW_CHUNK = 4096


@dataclass(frozen=True)
class CaptureRecord:
    """One read from one port: `t_ns` receive time (ns, the source's injected clock), `port` name,
    `seq` per-port chunk counter, `data` the bytes exactly as read."""

    t_ns: int
    port: str
    seq: int
    data: bytes

    def encode(self) -> bytes:
        """This record in the capture-file layout (also a compact MCAP message body)."""
        p = self.port.encode()
        return _HEAD.pack(self.t_ns, self.seq & 0xFFFFFFFF, len(p), len(self.data)) + p + self.data

    def as_dict(self) -> dict[str, object]:
        return {"record": "CaptureRecord", "t_ns": self.t_ns, "port": self.port, "seq": self.seq,
                "data": self.data.hex()}


def decode_record(blob: bytes) -> CaptureRecord:
    """Inverse of `CaptureRecord.encode` (raises `ParseError` on a malformed blob)."""
    if len(blob) < _HEAD.size:
        raise ParseError("capture record shorter than its header")
    t_ns, seq, plen, dlen = _HEAD.unpack_from(blob)
    if len(blob) != _HEAD.size + plen + dlen:
        raise ParseError(f"capture record length {len(blob)} != {_HEAD.size + plen + dlen}")
    try:
        port = blob[_HEAD.size:_HEAD.size + plen].decode()
    except UnicodeDecodeError as exc:
        raise ParseError(f"capture record port name is not UTF-8: {exc}") from None
    return CaptureRecord(t_ns, port, seq, bytes(blob[_HEAD.size + plen:]))


class CaptureWriter:
    """Appends `CaptureRecord`s to a capture file. Thread-safe use is the caller's job (the runtime
    writes from its consumer thread). `flush()` pushes to the OS so a crash loses at most the
    records after the last flush."""

    def __init__(self, target: str | os.PathLike[str] | BinaryIO) -> None:
        if isinstance(target, (str, os.PathLike)):
            self._f: BinaryIO = open(target, "wb")
            self._own = True
        else:
            self._f = target
            self._own = False
        self._f.write(MAGIC)
        self.records = 0

    def write(self, rec: CaptureRecord) -> None:
        self._f.write(rec.encode())
        self.records += 1

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.flush()
        if self._own:
            self._f.close()

    def __enter__(self) -> "CaptureWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _read_all(source: str | os.PathLike[str] | bytes) -> bytes:
    if isinstance(source, (bytes, bytearray)):
        return bytes(source)
    return Path(source).read_bytes()


def is_capture_file(blob: bytes) -> bool:
    return blob[:len(MAGIC)] == MAGIC


def read_capture(source: str | os.PathLike[str] | bytes) -> Iterator[CaptureRecord]:
    """The records of a capture file, in file order. A truncated final record is dropped silently
    (a crash mid-write); `ParseError` if the file does not start with the magic."""
    blob = _read_all(source)
    if not is_capture_file(blob):
        raise ParseError("not a capture file (missing HRCCAP magic)")
    yield from _records(blob)


def _records(blob: bytes) -> Iterator[CaptureRecord]:
    i = len(MAGIC)
    n = len(blob)
    while i + _HEAD.size <= n:
        t_ns, seq, plen, dlen = _HEAD.unpack_from(blob, i)
        j = i + _HEAD.size
        if j + plen + dlen > n:
            return
        port = blob[j:j + plen].decode(errors="replace")
        yield CaptureRecord(t_ns, port, seq, blob[j + plen:j + plen + dlen])
        i = j + plen + dlen


def iter_capture_chunks(source: str | os.PathLike[str] | bytes, port: str | None = None) -> Iterator[tuple[int, bytes]]:
    """(t_ns, bytes) chunks to feed a parser: the records of a capture file (only `port`'s when given),
    or a plain raw file in 4096-byte chunks at t_ns = 0."""
    blob = _read_all(source)
    if is_capture_file(blob):
        for rec in _records(blob):
            if port is None or rec.port == port:
                yield rec.t_ns, rec.data
        return
    for i in range(0, len(blob), RAW_CHUNK):
        yield 0, blob[i:i + RAW_CHUNK]


def replay(records: Iterable[CaptureRecord], parsers: dict[str, object]) -> list[tuple[str, object]]:
    """Feed each record to `parsers[record.port]` in order; returns (port, item) for every item produced.
    Records of ports without a parser are skipped."""
    out: list[tuple[str, object]] = []
    for rec in records:
        p = parsers.get(rec.port)
        if p is None:
            continue
        out.extend((rec.port, item) for item in p.feed(rec.data, rec.t_ns))  # type: ignore[attr-defined]
    return out


def write_capture_bytes(records: Iterable[CaptureRecord]) -> bytes:
    """A whole capture file in memory (tests, small tools)."""
    buf = io.BytesIO()
    w = CaptureWriter(buf)
    for r in records:
        w.write(r)
    return buf.getvalue()
