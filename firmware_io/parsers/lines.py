"""Base of the ASCII line protocols (MS5611 bridge lines, DWM1001 `lec`, TREK1000 `mc`).

Splits the stream on LF (a CR before it is dropped), holds a partial line across reads, and caps a line
at `max_line` bytes so garbage without newlines cannot grow the buffer: an over-long run is discarded
as skipped bytes and the parser waits for the next LF. Each complete line goes to `parse_line`, which
returns records, or raises `Reject(kind, why)` to discard the line (counted, parsing goes on).
"""
from __future__ import annotations

from firmware_io.errors import SKIPPED, ParseErrorEvent
from firmware_io.parsers.base import ParserStats, Reject


class LineParser:
    protocol = "lines"
    max_line = 512

    def __init__(self) -> None:
        self._buf = bytearray()
        self._discarding = False  # inside an over-long line: drop until the next LF
        self._t_ns = 0
        self.stats = ParserStats()

    def parse_line(self, line: bytes, t_ns: int) -> list[object]:  # pragma: no cover - abstract
        raise NotImplementedError

    def ignorable(self, line: bytes) -> bool:
        """Lines that are not data and not errors (blank lines, prompts, echoes): counted as skipped."""
        return not line.strip()

    def feed(self, data: bytes, t_ns: int) -> list[object]:
        buf = self._buf
        buf += data
        self._t_ns = t_ns
        out: list[object] = []
        start = 0
        while True:
            nl = buf.find(b"\n", start)
            if nl < 0:
                break
            line = bytes(buf[start:nl])
            start = nl + 1
            if self._discarding:
                self._discarding = False
                self._skip(out, t_ns, len(line) + 1, "over-long line")
                continue
            self._line(line[:-1] if line.endswith(b"\r") else line, len(line) + 1, t_ns, out)
        del buf[:start]
        if len(buf) > self.max_line:
            self._skip(out, t_ns, len(buf), "over-long line")
            buf.clear()
            self._discarding = True
        return out

    def flush(self) -> list[object]:
        """End of a capture: a trailing unterminated line is discarded (never guessed at)."""
        out: list[object] = []
        if self._buf:
            self._skip(out, self._t_ns, len(self._buf), "unterminated last line")
            self._buf.clear()
        return out

    def _skip(self, out: list[object], t_ns: int, n: int, why: str) -> None:
        self.stats.skipped_bytes += n
        out.append(ParseErrorEvent(t_ns, self.protocol, SKIPPED, n, why))

    def _line(self, line: bytes, n: int, t_ns: int, out: list[object]) -> None:
        if self.ignorable(line):
            self._skip(out, t_ns, n, "not a data line")
            return
        try:
            records = self.parse_line(line, t_ns)
        except Reject as r:
            # a rejected line's bytes are skipped bytes; the reason is counted on top
            self.stats.count_rejection(r.kind)
            self.stats.skipped_bytes += n
            out.append(ParseErrorEvent(t_ns, self.protocol, r.kind, n, str(r)))
            return
        self.stats.frames += 1
        out.extend(records)
