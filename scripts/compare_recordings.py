#!/usr/bin/env python3
"""Compare two recordings message by message (topic, log time, publish time, payload bytes), in file order.

    python scripts/compare_recordings.py BEFORE.mcap AFTER.mcap

For refactors that must not change behaviour: make a recording before and after the change (same scenario,
seed, method, duration) and compare. Metadata (build, config) is not compared: it says what made the file.
Exit 0 when every message is identical, 1 otherwise (the first differences are printed).
"""
from __future__ import annotations

import sys
from collections import Counter
from itertools import zip_longest

from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message


def messages(path: str):
    channels: dict[int, str] = {}
    with open(path, "rb") as f:
        for record in StreamReader(f, skip_magic=False).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                yield channels[record.channel_id], record.log_time, record.publish_time, record.data


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__)
        return 2
    per_topic, differences, n = Counter(), [], 0
    for a, b in zip_longest(messages(argv[0]), messages(argv[1])):
        n += 1
        if a != b:
            per_topic[(a or b)[0]] += 1
            if len(differences) < 10:
                differences.append(f"message {n}: {a and a[:3]} {a and a[3][:120]!r}\n"
                                   f"        vs {b and b[:3]} {b and b[3][:120]!r}")
    print(f"{n} messages compared, {sum(per_topic.values())} different")
    for topic, k in per_topic.most_common():
        print(f"  {topic}: {k}")
    print("\n".join(differences))
    return 0 if not per_topic else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
