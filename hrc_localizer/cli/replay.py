"""`replay`: re-run a recording through the pipeline (`--check` compares every output), and the incident
view `--at T` (what the system knew at T, plus a plot around it)."""
from __future__ import annotations

import argparse
from pathlib import Path

from hrc_localizer.cli._common import note
from hrc_localizer.errors import InputError

COMMAND = "replay"
HELP = "re-run an MCAP recording through the pipeline (--check: outputs must match; --at T: incident view)"
DESCRIPTION = HELP + """

--check exits 1 when any output differs from the recorded one (exactly for deterministic stages, within a
stated tolerance for learned models) or the recording is damaged (a CRC mismatch: compared up to the
damage), and works on a recording cut short by a crash (read up to its last flush). A recording gap (log
records the recorder dropped while its writer was behind, /runtime/log_gap) is reported with what was
dropped; the check covers everything before the first gap and says how much after it was not checked
(exit 0 when what was compared matched). Progress goes to stderr every 10 s of log time.
--at T prints the inputs and their ages, the estimate and covariance, the separation, S_p and the
speed scale with its reason at loop time T (seconds), and writes a PNG plot around T; a T outside the
recording is an error, a T inside a recording gap says that the data there was not recorded.
--out may not name the recording itself.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", help="RUN.mcap (rotated parts RUN-001.mcap, ... are read after it)")
    p.add_argument("--check", action="store_true", help="exit non-zero when any replayed output differs")
    p.add_argument("--out", help="write the replayed run to this MCAP")
    p.add_argument("--at", type=float, metavar="T", help="incident view at loop time T (s)")
    p.add_argument("--plot", help="PNG path for --at (default RUN-at-Ts.png next to the recording)")
    p.add_argument("--window", type=float, default=5.0, help="half-width of the --at plot window (s, default 5)")


def run(args) -> int:
    path = Path(args.recording)
    if not path.exists():
        raise InputError("no such recording", file=path)
    rc = 0
    if args.at is not None:
        from hrc_localizer.runtime.incident import incident
        try:
            text, png = incident(path, args.at, args.plot, args.window)
        except ValueError as exc:
            raise InputError(str(exc), file=path) from None
        print(text)
        note(f"plot: {png}" if png else "plot: skipped (matplotlib not installed)")
    if args.check or args.out or args.at is None:
        from hrc_localizer.runtime.replay import replay
        try:
            res = replay(path, args.out, note=note)
        except ValueError as exc:
            raise InputError(str(exc), file=path) from None
        print(res.report())
        if args.out:
            note(f"replayed run written to {args.out}")
        if args.check and not res.ok:
            rc = 1
    return rc
