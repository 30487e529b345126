"""Per-sensor health: staleness, arrival rate and sequence gaps, reported as `SensorStatus` records.

Pure: the watchdog is told what arrived and when (`observe`, with the record's `t_ns`), and asked at
a time of the caller's choosing (`check(t_ns)`); it never reads a clock, so replay gives the same
statuses. `check` returns one `SensorStatus` per configured sensor, the worst current state first by
precedence: disconnected > stale > gap > rate_low > ok. A sensor never heard from is "stale" (fail
safe: absence of data is never "ok").

* stale: nothing for longer than `stale_after_ns` (the record's age is in `age_ms`).
* gap: the sequence number skipped values since the last check (`detail` says how many were missed,
  or that the counter went backwards, e.g. a device reset). Reported once, by the next `check`.
* rate_low: fewer arrivals than `min_rate_hz` over the last `rate_window_ns`, judged only once the
  sensor has been observed for a whole window.
* disconnected: the source said the port is gone (`set_connected(sensor, False, ...)`).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Mapping

from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorStatus


@dataclass(frozen=True)
class WatchdogParams:
    """Limits for one sensor. `stale_after_ns` integer ns; `min_rate_hz` None disables the rate check;
    `seq_modulus` the counter's wrap (65536 for the tag frame, 256 for TREK1000), None for no seq check."""

    stale_after_ns: int = 200_000_000
    min_rate_hz: float | None = None
    rate_window_ns: int = 1_000_000_000
    seq_modulus: int | None = 65536


def sensor_key(record: object) -> str:
    """The watchdog name of a record's stream: RangeFrame/ImuSample -> `source`; BaroSample ->
    `<source>_<location>` (e.g. baro_tag, baro_base), as the MCAP topic names go."""
    if isinstance(record, BaroSample):
        return f"{record.source}_{record.location}"
    if isinstance(record, (RangeFrame, ImuSample)):
        return record.source
    raise TypeError(f"no sensor key for {type(record).__name__}")


class _State:
    __slots__ = ("last_t", "first_t", "last_seq", "arrivals", "gap_detail", "missed_total", "connected", "conn_detail")

    def __init__(self) -> None:
        self.last_t: int | None = None
        self.first_t: int | None = None
        self.last_seq: int | None = None
        self.arrivals: deque[int] = deque()
        self.gap_detail = ""
        self.missed_total = 0
        self.connected = True
        self.conn_detail = ""


class Watchdog:
    """Health of a set of named sensors (see module docstring)."""

    def __init__(self, params: Mapping[str, WatchdogParams]) -> None:
        self.params = dict(params)
        self._s = {name: _State() for name in self.params}

    def _state(self, sensor: str) -> _State:
        if sensor not in self._s:
            raise KeyError(f"watchdog: unknown sensor {sensor!r} (configured: {', '.join(self._s)})")
        return self._s[sensor]

    def observe(self, sensor: str, t_ns: int, seq: int | None = None) -> None:
        """Something from `sensor` arrived at `t_ns` (with its sequence number if it has one)."""
        s = self._state(sensor)
        p = self.params[sensor]
        if s.first_t is None:
            s.first_t = t_ns
        s.last_t = t_ns if s.last_t is None else max(s.last_t, t_ns)
        if p.min_rate_hz is not None:
            s.arrivals.append(t_ns)
        if seq is not None and p.seq_modulus:
            if s.last_seq is not None:
                m = p.seq_modulus
                missed = (seq - s.last_seq - 1) % m
                if missed and missed < m // 2:
                    s.missed_total += missed
                    s.gap_detail = f"missed {missed} (seq {s.last_seq} -> {seq})" if not s.gap_detail else \
                        f"{s.gap_detail}; missed {missed} (seq {s.last_seq} -> {seq})"
                elif missed:
                    s.gap_detail = f"sequence went back (seq {s.last_seq} -> {seq}): device reset or reorder"
            s.last_seq = seq

    def observe_record(self, record: object, sensor: str | None = None) -> None:
        """`observe` from a record's `t_ns` and `seq`; the sensor defaults to `sensor_key(record)`."""
        self.observe(sensor or sensor_key(record), record.t_ns, getattr(record, "seq", None))  # type: ignore[attr-defined]

    def set_connected(self, sensor: str, connected: bool, detail: str = "") -> None:
        """The source's word on the port (a `SensorStatus` "disconnected"/"ok" from `sources`)."""
        s = self._state(sensor)
        s.connected = connected
        s.conn_detail = detail

    def check(self, t_ns: int) -> list[SensorStatus]:
        """One status per sensor at `t_ns`. A gap is cleared once reported; while a worse state
        (disconnected, stale) is reported the gap is kept and reported after it."""
        out = []
        for name, s in self._s.items():
            p = self.params[name]
            age_ms = None if s.last_t is None else (t_ns - s.last_t) / 1e6
            if p.min_rate_hz is not None:
                while s.arrivals and s.arrivals[0] <= t_ns - p.rate_window_ns:
                    s.arrivals.popleft()
            if not s.connected:
                st, why = "disconnected", s.conn_detail or "port closed"
            elif s.last_t is None:
                st, why = "stale", "never received"
            elif t_ns - s.last_t > p.stale_after_ns:
                st, why = "stale", f"nothing for {age_ms:.1f} ms (limit {p.stale_after_ns / 1e6:.1f} ms)"
            elif s.gap_detail:
                st, why = "gap", s.gap_detail
                s.gap_detail = ""  # a gap is an event: reported once (kept while a worse state hides it)
            elif (p.min_rate_hz is not None and s.first_t is not None and t_ns - s.first_t >= p.rate_window_ns
                  and len(s.arrivals) < p.min_rate_hz * p.rate_window_ns / 1e9):
                rate = len(s.arrivals) * 1e9 / p.rate_window_ns
                st, why = "rate_low", f"{rate:.1f} Hz < {p.min_rate_hz:.1f} Hz"
            else:
                st, why = "ok", ""
            out.append(SensorStatus(t_ns=t_ns, sensor=name, state=st, detail=why, age_ms=age_ms))
        return out

    def missed_total(self, sensor: str) -> int:
        """Sequence numbers missed since start (for summaries)."""
        return self._state(sensor).missed_total
