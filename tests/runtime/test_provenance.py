"""Wall-clock provenance: a recording says when (UTC), where (host) and by what (version) it was made,
whether its run is reproducible, and how its log times (loop time from 0, never shifted) map to UTC."""
from __future__ import annotations

import time
from datetime import datetime, timedelta, timezone

from mcap.reader import make_reader

from hrc_localizer import __version__
from hrc_localizer.runtime.provenance import CLOCK_RECORD, SESSION_RECORD, clock_record


def _utc(text: str) -> datetime:
    t = datetime.fromisoformat(text)
    assert t.tzinfo is not None and t.utcoffset() == timedelta(0)
    return t


def test_a_simulated_recording_says_when_where_and_that_it_is_reproducible(task2_run):
    rec, _ = task2_run
    with open(rec, "rb") as f:  # a plain MCAP reader finds the records (Foxglove shows them as metadata)
        meta = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    session, clock = meta[SESSION_RECORD], meta[CLOCK_RECORD]
    assert session["host"] and session["version"] == __version__ and session["mode"] == "simulated"
    assert session["reproducible"] == "true"
    opened = _utc(session["utc_opened"])
    assert timedelta(0) <= datetime.now(timezone.utc) - opened < timedelta(days=1)
    zero = _utc(clock["log_time_zero_utc"])
    assert abs(int(clock["log_time_zero_utc_ns"]) - zero.timestamp() * 1e9) < 2_000  # the text, to the microsecond
    assert timedelta(0) <= zero - opened < timedelta(minutes=10)  # the loop starts after the recording opens
    assert "simulated" in clock["log_time"] and "log_time_zero_monotonic_ns" not in clock


class _LoopAt:
    def __init__(self, t_ns: int) -> None:
        self.t_ns = t_ns

    def now_ns(self) -> int:
        return self.t_ns


def test_realtime_log_times_map_to_utc_and_the_monotonic_clock():
    rec = clock_record(_LoopAt(5_000_000_000), "realtime")  # the loop has run 5 s
    utc_zero, mono_zero = time.time_ns() - 5_000_000_000, time.monotonic_ns() - 5_000_000_000
    assert abs(int(rec["log_time_zero_utc_ns"]) - utc_zero) < 1_000_000_000
    assert abs(int(rec["log_time_zero_monotonic_ns"]) - mono_zero) < 1_000_000_000
    assert "log_time_zero_utc_ns + its log time" in rec["log_time"]
