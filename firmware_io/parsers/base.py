"""Shared pieces of the stream parsers: running statistics and the rejection of one frame or line."""
from __future__ import annotations

from dataclasses import dataclass

from firmware_io.errors import BAD_CHECKSUM, BAD_FRAME


class Reject(Exception):
    """Raised by a parser's per-frame or per-line decoder to discard that item (counted, parsing goes
    on): `kind` is an errors.* constant, the message the event's detail."""

    def __init__(self, kind: str, why: str) -> None:
        super().__init__(why)
        self.kind = kind


@dataclass
class ParserStats:
    """Running counts of one parser. `frames` counts frames accepted (checksum and content good)."""

    frames: int = 0
    bad_checksum: int = 0
    skipped_bytes: int = 0
    bad_frame: int = 0

    def count_rejection(self, kind: str) -> None:
        """One frame or line discarded as `kind` (only bad checksums and bad frames have a counter)."""
        if kind == BAD_CHECKSUM:
            self.bad_checksum += 1
        elif kind == BAD_FRAME:
            self.bad_frame += 1

    def as_dict(self) -> dict[str, int]:
        return {"frames": self.frames, "bad_checksum": self.bad_checksum, "skipped_bytes": self.skipped_bytes}
