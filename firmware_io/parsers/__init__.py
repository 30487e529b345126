"""Sans-I/O stream parsers: bytes in, records and `ParseErrorEvent`s out. No I/O, no clock.

Every parser has `feed(data: bytes, t_ns: int) -> list[record | ParseErrorEvent]` and keeps partial
frames across calls; `t_ns` (integer nanoseconds) is the receive time of `data` and becomes the time
of every record completed by that call. `stats` counts frames, bad checksums and skipped bytes.
`make_parser(protocol)` builds one by its protocol name (the names `decode --protocol` accepts).
"""
from __future__ import annotations

from firmware_io.parsers.base import ParserStats
from firmware_io.parsers.registry import PROTOCOLS, make_parser, make_stream

__all__ = ["ParserStats", "PROTOCOLS", "make_parser", "make_stream"]
