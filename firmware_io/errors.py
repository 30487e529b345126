"""The one error type of firmware_io, and the parse-error event that parsers return in-band.

Parsers fed a byte stream never raise on bad bytes: a corrupted or foreign byte is a fact about the
wire, not a bug, so it comes back as a `ParseErrorEvent` in the list `feed()` returns, and parsing
continues at the next plausible frame start. `ParseError` is raised only where a caller asked for one
complete thing and it is not there (decoding a single frame with `decode_*`, an unknown protocol name,
a malformed capture file). The CLI catches `ParseError` by this exact name and prints one line.
"""
from __future__ import annotations

from dataclasses import dataclass


class ParseError(Exception):
    """Bytes that do not form what the caller asked for. `str()` is a complete one-line message."""


# Kinds of ParseErrorEvent, shared by every parser so summaries can add them up.
BAD_CHECKSUM = "bad_checksum"   # a frame with a valid header and length whose checksum/CRC fails
SKIPPED = "skipped_bytes"        # bytes discarded while hunting for a frame start
BAD_FRAME = "bad_frame"          # checksum fine (or absent) but the content is impossible (length, field)
BAD_PROM = "bad_prom"            # MS5611 PROM whose CRC4 fails: kept out, samples wait for a good PROM
NO_PROM = "no_prom"              # MS5611 raw words before any valid PROM: cannot be compensated


@dataclass(frozen=True)
class ParseErrorEvent:
    """Something a parser threw away, returned in-band with the records.

    `t_ns` is the receive time of the `feed()` call that revealed the problem; `n_bytes` how many bytes
    were discarded (0 when a decoded frame was rejected for its content); `kind` one of the module
    constants above; `detail` says why in words.
    """

    t_ns: int
    protocol: str
    kind: str
    n_bytes: int = 0
    detail: str = ""
