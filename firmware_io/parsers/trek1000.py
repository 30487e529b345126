"""Decawave TREK1000 / EVK1000 (DecaRangeRTLS firmware) range report lines, 115200 baud 8N1:

    mc <mask> <r0> <r1> <r2> <r3> <nranges> <rseq> <debug> <aT:A>

e.g. `mc 07 000004ec 000008ee 0000087e 00000000 6cc0 0a 00a0642b a0:0`. `mask` (hex) says which of the
four tag-anchor ranges r0..r3 are valid (bit i -> anchor i); ranges are hexadecimal millimetres;
`nranges` a 16-bit running count, `rseq` the 8-bit range sequence number (kept as `RangeFrame.seq`),
`debug` a diagnostic word, and `aT:A` / `tT:A` names the tag T and the reporting unit A. `mc` lines carry
the range-bias-corrected tag-anchor ranges; `mr` (raw) and `ma` (anchor-anchor) lines are recognised
and skipped unless `kind="mr"` is asked for. No checksum: only malformed lines can be detected.
Anchor names are the anchor indices "0".."3" (or `anchor_map` names).
"""
from __future__ import annotations

import re
from typing import Mapping

from firmware_io.errors import BAD_FRAME, SKIPPED, ParseError
from firmware_io.parsers import anchors
from firmware_io.parsers.base import Reject
from firmware_io.parsers.lines import LineParser
from firmware_io.records import RangeFrame

PROTOCOL = "trek1000"
SEQ_MODULUS = 1 << 8  # rseq is one byte
ANCHORS = 4  # ranges r0..r3, one mask bit each
MM_PER_M = 1000.0
_LINE = re.compile(rb"(m[cra]) ([0-9a-fA-F]{2}) ([0-9a-fA-F]{8}) ([0-9a-fA-F]{8}) ([0-9a-fA-F]{8}) ([0-9a-fA-F]{8}) "
                   rb"([0-9a-fA-F]{4}) ([0-9a-fA-F]{2}) ([0-9a-fA-F]{8}) ([at])(\d+):(\d+)")


def _parse(line: bytes, t_ns: int, kind: bytes, anchor_map: Mapping[str, str] | None, source: str,
           tag_id: int | None) -> list[RangeFrame]:
    m = _LINE.fullmatch(line.strip())
    if m is None:
        raise Reject(BAD_FRAME, "not a TREK1000 range line")
    if m.group(1) != kind:
        raise Reject(SKIPPED, f"{m.group(1).decode()} line (not {kind.decode()})")
    if tag_id is not None and int(m.group(11)) != tag_id:
        raise Reject(SKIPPED, f"tag {int(m.group(11))} is not tag {tag_id}")
    mask = int(m.group(2), 16)
    if mask >> ANCHORS:
        raise Reject(BAD_FRAME, f"mask 0x{mask:02x} names more than {ANCHORS} anchors")
    ranges: dict[str, float] = {}
    for i in range(ANCHORS):
        if mask >> i & 1:
            mm = int(m.group(3 + i), 16)
            if mm >= 1 << 31:
                mm -= 1 << 32  # the firmware prints an int32: negative ranges do occur
            ranges[anchors.name(str(i), anchor_map)] = mm / MM_PER_M
    return [RangeFrame(t_ns=t_ns, ranges_m=ranges, seq=int(m.group(8), 16), source=source)]


class Trek1000Parser(LineParser):
    """Incremental TREK1000 parser; `RangeFrame`s from the `kind` lines ("mc" default, or "mr")."""

    protocol = PROTOCOL
    max_line = 128

    def __init__(self, kind: str = "mc", anchor_map: Mapping[str, str] | None = None, source: str = "uwb",
                 tag_id: int | None = None) -> None:
        super().__init__()
        self.kind = kind.encode()
        self.anchor_map = dict(anchor_map or {})
        self.source = source
        self.tag_id = tag_id

    def parse_line(self, line: bytes, t_ns: int) -> list[object]:
        return list(_parse(line, t_ns, self.kind, self.anchor_map, self.source, self.tag_id))


def decode_line(line: str | bytes, t_ns: int = 0, kind: str = "mc") -> RangeFrame | None:
    """Decode one line; None for a well-formed line of another kind; `ParseError` if malformed."""
    b = line.encode() if isinstance(line, str) else line
    try:
        return _parse(b, t_ns, kind.encode(), None, "uwb", None)[0]
    except Reject as r:
        if r.kind == SKIPPED:
            return None
        raise ParseError(f"trek1000: {r}") from None


def encode_mc(frame: RangeFrame, *, nranges: int = 0, tag_id: int = 0, anchor_id: int = 0, kind: str = "mc",
              anchor_map: Mapping[str, str] | None = None) -> bytes:
    """The line a TREK1000 unit prints for `frame` (anchor keys "0".."3" or mapped); ranges to 1 mm."""
    mask = 0
    mm = [0] * ANCHORS
    for anchor, r in frame.ranges_m.items():
        i = int(anchors.device_id(anchor, anchor_map))
        if not 0 <= i < ANCHORS:
            raise ParseError(f"trek1000: anchor index {i} outside 0..{ANCHORS - 1}")
        mask |= 1 << i
        mm[i] = int(round(r * MM_PER_M)) & 0xFFFFFFFF
    seq = (frame.seq or 0) % SEQ_MODULUS
    return (f"{kind} {mask:02x} " + " ".join(f"{v:08x}" for v in mm)
            + f" {nranges & 0xFFFF:04x} {seq:02x} 00000000 a{tag_id}:{anchor_id}\r\n").encode()
