"""Shared pieces of the stream parsers: statistics and the byte buffer with a bounded size."""
from __future__ import annotations

from dataclasses import dataclass

from firmware_io.errors import BAD_CHECKSUM, BAD_FRAME, SKIPPED, ParseErrorEvent


@dataclass
class ParserStats:
    """Running counts of one parser. `frames` counts frames accepted (checksum and content good)."""

    frames: int = 0
    bad_checksum: int = 0
    skipped_bytes: int = 0
    bad_frame: int = 0

    def count(self, event: ParseErrorEvent) -> None:
        if event.kind == BAD_CHECKSUM:
            self.bad_checksum += 1
        elif event.kind == SKIPPED:
            self.skipped_bytes += event.n_bytes
        elif event.kind == BAD_FRAME:
            self.bad_frame += 1

    def as_dict(self) -> dict[str, int]:
        return {"frames": self.frames, "bad_checksum": self.bad_checksum, "skipped_bytes": self.skipped_bytes}


def skipped(protocol: str, t_ns: int, n: int, why: str = "no frame header") -> ParseErrorEvent:
    return ParseErrorEvent(t_ns=t_ns, protocol=protocol, kind=SKIPPED, n_bytes=n, detail=why)
