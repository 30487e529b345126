"""The sync-scan loop of the binary protocols (JY901, NLink, tag and base frames), written once.

A binary protocol is described by a `Framing` (its sync byte, how long the frame starting at an offset
is, its checksum) and by the parser's `decode` (an accepted frame's content to records).
`FrameScanner` owns everything in between:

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

The kind byte, a fixed length and the checksum are data, not callbacks, because they are checked for
every frame: the scanner tests them inline (the byte sums with the C builtin `sum`), so the shared loop
costs about what a loop written for one protocol would.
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
class Checksum:
    """A frame's checksum: `compute(frame[start:len - size]) & mask` must equal the `size`-byte
    little-endian value (`size` 1 or 2) that ends the frame."""

    compute: Callable[[bytes | bytearray], int]
    start: int
    size: int
    mask: int

    def __post_init__(self) -> None:
        if self.size not in (1, 2):
            raise ValueError(f"checksum size is 1 or 2 bytes, got {self.size}")

    def of(self, covered: bytes | bytearray) -> int:
        """The checksum value of the covered bytes (what an encoder appends)."""
        return self.compute(covered) & self.mask


BYTE_SUM = Checksum(compute=sum, start=0, size=1, mask=0xFF)
"""Low byte of the sum of every byte before it (JY901, NLink)."""


@dataclass(frozen=True)
class Framing:
    """How a binary protocol's frames are found in a byte stream.

    sync             first byte of every frame (what the search looks for)
    kinds            the values the byte after it may have (frame type, mark or kind); any other value:
                     the sync byte does not start a frame
    header_len       bytes that must be buffered before a candidate is judged (at least 2)
    frame_length     the length in bytes of every frame, or `(buf, i, n) -> int` giving the length of
                     the frame whose header (`header_len` bytes, kind valid) starts at `buf[i]`, with
                     `n` bytes buffered: > 0, `NEED_MORE` when it depends on bytes not there yet, or
                     `NOT_A_FRAME` when the header announces an impossible length
    checksum         how the complete frame is checked
    checksum_detail  `(buf, i, length) -> str`: the detail of the `bad_checksum` event of the frame
                     `buf[i:i + length]`
    """

    sync: int
    kinds: frozenset[int]
    header_len: int
    frame_length: int | Callable[[bytearray, int, int], int]
    checksum: Checksum
    checksum_detail: Callable[[bytearray, int, int], str]

    def __post_init__(self) -> None:
        if self.header_len < 2:
            raise ValueError("a header holds at least the sync and the kind byte")


class FrameScanner:
    """Base of the binary stream parsers: subclasses set `protocol` and `framing` and define `decode`.

    `feed(data, t_ns)` returns the records of the frames it completed and the `ParseErrorEvent`s, in
    stream order; every item gets `t_ns`."""

    protocol: str
    framing: Framing

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = ParserStats()
        f = self.framing
        c = f.checksum
        fixed = f.frame_length if isinstance(f.frame_length, int) else 0
        # everything the loop needs, read once per feed
        self._scan = (f.sync, f.kinds, f.header_len, fixed, f.frame_length, c.compute, c.start, c.size, c.mask)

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
        sync, kinds, header_len, fixed, frame_length, compute, start, size, mask = self._scan
        stats = self.stats
        out: list[object] = []
        n = len(buf)
        i = 0
        skip = 0  # skipped bytes not reported yet
        frames = 0  # frames accepted by this call (added to stats once, at the end)
        while True:
            if i >= n or buf[i] != sync:  # frames back to back need no search
                j = buf.find(sync, i)
                if j < 0:
                    skip += n - i
                    i = n
                    break
                skip += j - i
                i = j
            if n - i < header_len:
                break
            if buf[i + 1] not in kinds:
                skip += 1
                i += 1
                continue
            if fixed:
                length = fixed
            else:
                length = frame_length(buf, i, n)
                if length <= 0:
                    if length == NEED_MORE:
                        break
                    skip += 1  # NOT_A_FRAME
                    i += 1
                    continue
            if n - i < length:
                k = self._next_complete(i + 1)
                if k < 0:
                    break
                skip += k - i
                i = k
                continue
            end = i + length - size  # `_checksum_ok`, inline: it runs for every frame
            stored = buf[end] if size == 1 else buf[end] | buf[end + 1] << 8
            if compute(buf[i + start:end]) & mask != stored:
                stats.bad_checksum += 1
                out.append(ParseErrorEvent(t_ns, self.protocol, BAD_CHECKSUM, 0,
                                           self.framing.checksum_detail(buf, i, length)))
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
            frames += 1
            i += length
        del buf[:i]
        stats.frames += frames
        if skip:
            self._skipped(out, t_ns, skip)
        return out

    def _skipped(self, out: list[object], t_ns: int, n: int) -> None:
        self.stats.skipped_bytes += n
        out.append(ParseErrorEvent(t_ns, self.protocol, SKIPPED, n, NO_HEADER))

    def _checksum_ok(self, i: int, length: int) -> bool:
        compute, start, size, mask = self._scan[5:]
        buf = self._buf
        end = i + length - size
        stored = buf[end] if size == 1 else buf[end] | buf[end + 1] << 8
        return compute(buf[i + start:end]) & mask == stored

    def _next_complete(self, start: int) -> int:
        """Offset of the first sync byte at or after `start` that begins a complete checksum-valid
        frame within the buffer, or -1."""
        buf = self._buf
        n = len(buf)
        sync, kinds, header_len, fixed, frame_length = self._scan[:5]
        k = buf.find(sync, start)
        while k >= 0:
            if n - k >= header_len and buf[k + 1] in kinds:
                length = fixed or frame_length(buf, k, n)
                if 0 < length <= n - k and self._checksum_ok(k, length):
                    return k
            k = buf.find(sync, k + 1)
        return -1
