"""The sync-scan loop of the binary protocols (JY901, NLink, tag and base frames), written once.

A binary protocol is described by a `Framing` (its sync byte, how long the frame starting at an offset
is, and whether its checksum holds) and by the parser's `decode` (the accepted frame's content to
records). `FrameScanner` owns everything in between:

* the buffer: bytes of a frame not complete yet are held across `feed` calls, at most one frame;
* the search: the next sync byte; bytes before it are skipped bytes, reported as one
  `skipped_bytes` event just before the next accepted frame or at the end of the call;
* a candidate that is not a frame (`frame_length` says so), fails its checksum (`bad_checksum`) or
  whose content `decode` rejects (`bad_frame`) costs one byte: the search restarts inside it, so a
  good frame that starts inside a broken one is found;
* the look-ahead: a false sync announcing a long frame would stall real frames behind it until that
  many bytes arrived; when a complete, checksum-valid frame starts later in the buffer, the candidate
  cannot be real (frames do not overlap) and the search moves to that frame;
* `stats`: frames accepted, bad checksums, bad frames, skipped bytes (every byte not part of an
  accepted frame).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from firmware_io.errors import BAD_CHECKSUM, SKIPPED, ParseErrorEvent
from firmware_io.parsers.base import ParserStats, Reject

# `Framing.frame_length` results that are not a length
NEED_MORE = 0     # the buffered bytes cannot tell yet: wait for the next read
NOT_A_FRAME = -1  # the sync byte at this offset does not start a frame of this protocol

NO_HEADER = "no frame header"  # the detail of every skipped-bytes event


@dataclass(frozen=True)
class Framing:
    """How a binary protocol's frames are found in a byte stream.

    sync            first byte of every frame (what the search looks for)
    frame_length    `(buf, i, n) -> int`: for the sync byte at `buf[i]`, with `n` bytes buffered, the
                    total frame length in bytes (> 0), `NEED_MORE` or `NOT_A_FRAME`; it may read only
                    `buf[i:n]`, and it answers `NEED_MORE` rather than guess from bytes not yet there
    checksum_error  `(buf, i, length) -> str | None`: None when the checksum of the complete frame
                    `buf[i:i + length]` holds, else the detail of the `bad_checksum` event
    """

    sync: int
    frame_length: Callable[[bytearray, int, int], int]
    checksum_error: Callable[[bytearray, int, int], str | None]


class FrameScanner:
    """Base of the binary stream parsers: subclasses set `protocol` and `framing` and define `decode`.

    `feed(data, t_ns)` returns the records of the frames it completed and the `ParseErrorEvent`s, in
    stream order; every item gets `t_ns`."""

    protocol: str
    framing: Framing

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = ParserStats()

    def decode(self, buf: bytearray, i: int, length: int, t_ns: int) -> list[object]:  # pragma: no cover - abstract
        """The records of the checksum-valid frame `buf[i:i + length]`; raise `Reject(BAD_FRAME, why)`
        when its content is impossible (the frame then counts as a bad frame and nothing is emitted)."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget a partial frame held from earlier reads."""
        self._buf.clear()

    def feed(self, data: bytes, t_ns: int) -> list[object]:
        buf = self._buf
        buf += data
        find = buf.find
        framing = self.framing
        sync, frame_length, checksum_error = framing.sync, framing.frame_length, framing.checksum_error
        stats = self.stats
        out: list[object] = []
        n = len(buf)
        i = 0
        skip = 0  # skipped bytes not reported yet
        while True:
            j = find(sync, i)
            if j < 0:
                skip += n - i
                i = n
                break
            skip += j - i
            i = j
            length = frame_length(buf, i, n)
            if length == NEED_MORE:
                break
            if length == NOT_A_FRAME:
                skip += 1
                i += 1
                continue
            if n - i < length:
                k = self._next_complete(i + 1)
                if k < 0:
                    break
                skip += k - i
                i = k
                continue
            why = checksum_error(buf, i, length)
            if why is not None:
                stats.bad_checksum += 1
                out.append(ParseErrorEvent(t_ns, self.protocol, BAD_CHECKSUM, 0, why))
                skip += 1
                i += 1
                continue
            try:
                records = self.decode(buf, i, length, t_ns)
            except Reject as r:
                stats.count_rejection(r.kind)
                out.append(ParseErrorEvent(t_ns, self.protocol, r.kind, 0, str(r)))
                skip += 1
                i += 1
                continue
            if skip:
                self._skipped(out, t_ns, skip)
                skip = 0
            out += records
            stats.frames += 1
            i += length
        del buf[:i]
        if skip:
            self._skipped(out, t_ns, skip)
        return out

    def _skipped(self, out: list[object], t_ns: int, n: int) -> None:
        self.stats.skipped_bytes += n
        out.append(ParseErrorEvent(t_ns, self.protocol, SKIPPED, n, NO_HEADER))

    def _next_complete(self, start: int) -> int:
        """Offset of the first sync byte at or after `start` that begins a complete checksum-valid
        frame within the buffer, or -1."""
        buf = self._buf
        n = len(buf)
        framing = self.framing
        k = buf.find(framing.sync, start)
        while k >= 0:
            length = framing.frame_length(buf, k, n)
            if 0 < length <= n - k and framing.checksum_error(buf, k, length) is None:
                return k
            k = buf.find(framing.sync, k + 1)
        return -1
