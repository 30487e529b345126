"""Qorvo (Decawave) DWM1001 shell `lec` output: one CSV line per ranging epoch.

After `lec` is typed in the UART shell (115200 baud) a tag prints, per epoch:

    DIST,<n>,AN0,<id>,<x>,<y>,<z>,<dist>,AN1,<id>,<x>,<y>,<z>,<dist>,...[,POS,<x>,<y>,<z>,<qf>]

`<id>` is the anchor's 16-bit short address in hex (e.g. 1151), x y z its configured position (m),
`<dist>` the measured range (m, two decimals), and the optional POS block the module's own position
estimate (ignored here: the localizer computes its own). A line is accepted only if it has exactly
`n` anchor blocks, every number parses and is finite. There is no checksum: a digit changed into
another digit cannot be detected, only malformed lines are. Shell prompts (`dwm>`), echoes and blank
lines are skipped.
"""
from __future__ import annotations

import math
from typing import Mapping

from firmware_io.errors import BAD_FRAME, ParseError
from firmware_io.parsers import anchors
from firmware_io.parsers.base import Reject
from firmware_io.parsers.lines import LineParser
from firmware_io.records import RangeFrame

PROTOCOL = "dwm1001-lec"


def _float(b: bytes) -> float:
    try:
        v = float(b)
    except ValueError:
        raise Reject(BAD_FRAME, f"not a number: {b[:16]!r}") from None
    if not math.isfinite(v):
        raise Reject(BAD_FRAME, "non-finite number")
    return v


def _parse(line: bytes, t_ns: int, anchor_map: Mapping[str, str] | None, source: str) -> RangeFrame:
    f = line.strip().split(b",")
    if f[0] != b"DIST" or len(f) < 2 or not f[1].isdigit():
        raise Reject(BAD_FRAME, "not a DIST line")
    n = int(f[1])
    pos_at = 2 + 6 * n
    tail = f[pos_at:]
    if len(f) < pos_at or not (tail == [] or (len(tail) == 5 and tail[0] == b"POS")):
        raise Reject(BAD_FRAME, f"{n} anchors announced, fields do not match")
    ranges: dict[str, float] = {}
    for k in range(n):
        blk = f[2 + 6 * k: 8 + 6 * k]
        if blk[0] != b"AN%d" % k:
            raise Reject(BAD_FRAME, f"expected AN{k}, got {blk[0][:8]!r}")
        aid = blk[1]
        if not (1 <= len(aid) <= 4 and all(c in b"0123456789ABCDEFabcdef" for c in aid)):
            raise Reject(BAD_FRAME, f"bad anchor id {aid[:8]!r}")
        for v in blk[2:5]:
            _float(v)
        ranges[anchors.name(aid.decode().upper(), anchor_map)] = _float(blk[5])
    for v in tail[1:]:
        _float(v)
    return RangeFrame(t_ns=t_ns, ranges_m=ranges, source=source)


class LecParser(LineParser):
    """Incremental `lec` parser: `RangeFrame`s keyed by anchor short id (or `anchor_map` names)."""

    protocol = PROTOCOL
    max_line = 1024

    def __init__(self, anchor_map: Mapping[str, str] | None = None, source: str = "uwb") -> None:
        super().__init__()
        self.anchor_map = dict(anchor_map or {})
        self.source = source

    def ignorable(self, line: bytes) -> bool:
        s = line.strip()
        return not s or s.startswith(b"dwm>") or s == b"lec"

    def parse_line(self, line: bytes, t_ns: int) -> list[object]:
        return [_parse(line, t_ns, self.anchor_map, self.source)]


def decode_line(line: str | bytes, t_ns: int = 0, anchor_map: Mapping[str, str] | None = None) -> RangeFrame:
    """Decode one `lec` line; `ParseError` if it is not one."""
    b = line.encode() if isinstance(line, str) else line
    try:
        return _parse(b.rstrip(b"\r\n"), t_ns, anchor_map, "uwb")
    except Reject as r:
        raise ParseError(f"dwm1001-lec: {r}") from None


def encode_lec(frame: RangeFrame, anchor_positions_m: Mapping[str, tuple[float, float, float]] | None = None,
               anchor_map: Mapping[str, str] | None = None, pos_m: tuple[float, float, float] | None = None,
               qf: int = 50) -> bytes:
    """The `lec` line a DWM1001 tag prints for `frame`. Anchor keys must be (or map to) hex short ids;
    ranges are printed with two decimals, as the firmware does (so they round-trip to 1 cm)."""
    parts = [b"DIST", str(len(frame.ranges_m)).encode()]
    for k, (anchor, r) in enumerate(frame.ranges_m.items()):
        aid = anchors.device_id(anchor, anchor_map)
        x, y, z = (anchor_positions_m or {}).get(anchor, (0.0, 0.0, 0.0))
        parts += [b"AN%d" % k, aid.encode(), b"%.2f" % x, b"%.2f" % y, b"%.2f" % z, b"%.2f" % r]
    if pos_m is not None:
        parts += [b"POS", b"%.2f" % pos_m[0], b"%.2f" % pos_m[1], b"%.2f" % pos_m[2], b"%d" % qf]
    return b",".join(parts) + b"\r\n"
