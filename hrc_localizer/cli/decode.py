"""`hrc-localizer decode --protocol NAME CAPTURE.bin`: decode a serial capture to JSON lines.

One JSON object per accepted frame (or record), then the summary line
`{"frames": N, "bad_checksum": N, "skipped_bytes": N}`. CAPTURE.bin is either a plain file of the raw
bytes read from the port (decoded with t_ns = 0) or a capture file written by
`firmware_io.capture.CaptureWriter` (decoded with the recorded receive times, chunk by chunk, exactly
as the live parser saw them).
"""
from __future__ import annotations

import json
import sys

from firmware_io.capture import iter_capture_chunks
from firmware_io.errors import ParseErrorEvent
from firmware_io.jsonify import to_dict
from firmware_io.parsers.registry import PROTOCOLS, describe, make_parser

COMMAND = "decode"
HELP = "decode a raw serial capture to JSON lines and a summary line"
DESCRIPTION = HELP + "\n\nprotocols:\n" + "\n".join(f"  {p:12s} {describe(p)}" for p in PROTOCOLS)


def add_arguments(parser) -> None:
    parser.add_argument("--protocol", required=True, choices=PROTOCOLS, metavar="NAME",
                        help="one of: " + ", ".join(PROTOCOLS))
    parser.add_argument("capture", metavar="CAPTURE.bin", help="raw bytes, or a firmware_io capture file")
    parser.add_argument("--port", default=None,
                        help="with a multi-port capture file: decode only this port (default: all bytes)")
    parser.add_argument("--errors", action="store_true", help="also print each parse error as a JSON line")


def run(args) -> int:
    parser = make_parser(args.protocol)
    out = sys.stdout
    write = out.write
    for t_ns, data in iter_capture_chunks(args.capture, port=args.port):
        for item in parser.feed(data, t_ns):
            if isinstance(item, ParseErrorEvent) and not args.errors:
                continue
            write(json.dumps(to_dict(item), separators=(",", ":")) + "\n")
    flush = getattr(parser, "flush", None)
    if flush is not None:
        for item in flush():
            if not isinstance(item, ParseErrorEvent) or args.errors:
                write(json.dumps(to_dict(item), separators=(",", ":")) + "\n")
    write(json.dumps(parser.stats.as_dict()) + "\n")
    return 0
