"""Compare two recordings message by message: topic, log time, publish time and payload bytes, in file order
(across rotated parts; CRCs checked). Metadata (build, session, clock) is not compared: it says what made a
file and when, not what the run computed.

    python -m hrc_localizer.runtime.compare BEFORE.mcap AFTER.mcap [--topics /raw/tag,/truth/hand]

For refactors that must not change behaviour: record the same run (scenario, seed, method, duration) before
and after the change and compare. The determinism tests compare runs made twice in one process and in two
processes. Exit 0 when every message is identical and both files were read to their end, 1 otherwise (the
first differences are printed), 2 for a wrong command line.
"""
from __future__ import annotations

import os
import sys
from collections import Counter
from dataclasses import dataclass, field
from itertools import zip_longest
from pathlib import Path
from typing import Collection

from hrc_localizer.errors import InputError
from hrc_localizer.runtime.recording import RecordingInfo, iter_recording

EXAMPLES = 10        # differences kept for the report
PAYLOAD_SHOWN = 120  # bytes of a differing payload shown in the report


@dataclass
class RecordingDiff:
    """What `compare_recordings` found: messages compared, differing ones per topic (a message present in
    only one file counts as different), the first few differences, and how each file's read ended."""

    compared: int = 0
    different: Counter = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)
    unread: list[str] = field(default_factory=list)  # a file that was truncated or damaged: why

    @property
    def identical(self) -> bool:
        return not self.different and not self.unread

    def report(self) -> str:
        lines = [f"{self.compared} messages compared, {sum(self.different.values())} different"]
        lines += [f"  {topic}: {k}" for topic, k in self.different.most_common()]
        lines += [f"  not read to its end: {why}" for why in self.unread]
        lines += self.examples
        return "\n".join(lines)


def _shown(message: tuple[str, int, int, bytes] | None) -> str:
    if message is None:
        return "(no message)"
    topic, log_time, publish_time, data = message
    return f"{topic} log {log_time} publish {publish_time} {data[:PAYLOAD_SHOWN]!r}"


def compare_recordings(a: str | os.PathLike[str], b: str | os.PathLike[str],
                       topics: Collection[str] | None = None) -> RecordingDiff:
    """Compare the messages of recordings `a` and `b` (only `topics`, when given) pairwise in file order;
    `InputError` when one is missing, empty or not MCAP."""
    for path in (a, b):
        if not Path(path).is_file():
            raise InputError("no such recording", file=path)
    diff = RecordingDiff()
    infos = (RecordingInfo(), RecordingInfo())
    wanted = None if topics is None else set(topics)
    for x, y in zip_longest(iter_recording(a, infos[0], wanted), iter_recording(b, infos[1], wanted)):
        diff.compared += 1
        if x != y:
            diff.different[(x or y)[0]] += 1
            if len(diff.examples) < EXAMPLES:
                diff.examples.append(f"message {diff.compared}: {_shown(x)}\n        vs {_shown(y)}")
    for path, info in zip((a, b), infos):
        if info.corrupt or info.truncated:
            diff.unread.append(f"{path}: {info.corrupt or info.truncation_detail}")
    return diff


def main(argv: list[str]) -> int:
    topics = None
    if len(argv) == 4 and argv[2] == "--topics":
        topics, argv = [t for t in argv[3].split(",") if t], argv[:2]
    if len(argv) != 2:
        print(__doc__)
        return 2
    try:
        diff = compare_recordings(argv[0], argv[1], topics)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(diff.report())
    return 0 if diff.identical else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
