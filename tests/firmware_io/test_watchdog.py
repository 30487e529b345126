"""Watchdog: staleness, rate, sequence gaps, disconnection; pure functions of the times given."""
from __future__ import annotations

from firmware_io.records import BaroSample
from firmware_io.watchdog import Watchdog, WatchdogParams, sensor_key

MS = 1_000_000


def states(wd, t):
    return {s.sensor: s.state for s in wd.check(t)}


def test_never_seen_is_stale_then_ok_then_stale():
    wd = Watchdog({"uwb": WatchdogParams(stale_after_ns=100 * MS)})
    (s,) = wd.check(0)
    assert s.state == "stale" and s.detail == "never received" and s.age_ms is None
    wd.observe("uwb", 10 * MS, seq=0)
    (s,) = wd.check(60 * MS)
    assert s.state == "ok" and s.age_ms == 50.0
    (s,) = wd.check(111 * MS)
    assert s.state == "stale" and s.age_ms == 101.0


def test_sequence_gap_reported_once_with_count_and_wrap():
    wd = Watchdog({"tag": WatchdogParams(stale_after_ns=10**9, seq_modulus=65536)})
    for t, seq in ((0, 65534), (1, 65535), (2, 0), (3, 3)):   # wraps cleanly, then misses 1 and 2
        wd.observe("tag", t * MS, seq)
    (s,) = wd.check(4 * MS)
    assert s.state == "gap" and "missed 2" in s.detail
    assert states(wd, 5 * MS) == {"tag": "ok"} and wd.missed_total("tag") == 2
    wd.observe("tag", 6 * MS, 1)   # went back: a device reset, not 65533 lost frames
    (s,) = wd.check(7 * MS)
    assert s.state == "gap" and "went back" in s.detail and wd.missed_total("tag") == 2


def test_rate_low_only_after_a_full_window():
    wd = Watchdog({"imu": WatchdogParams(stale_after_ns=500 * MS, min_rate_hz=15.0, rate_window_ns=1000 * MS,
                                         seq_modulus=None)})
    for k in range(10):  # 10 Hz
        wd.observe("imu", k * 100 * MS)
    assert states(wd, 950 * MS) == {"imu": "ok"}   # less than a window observed: no verdict yet
    for k in range(10, 20):
        wd.observe("imu", k * 100 * MS)
    (s,) = wd.check(1950 * MS)
    assert s.state == "rate_low" and s.detail.startswith("10.0 Hz")
    for k in range(40):  # then 20 Hz
        wd.observe("imu", 2000 * MS + k * 50 * MS)
    assert states(wd, 3950 * MS) == {"imu": "ok"}


def test_disconnected_beats_everything_and_gap_survives_it():
    wd = Watchdog({"baro_base": WatchdogParams()})
    wd.observe_record(BaroSample(t_ns=0, location="base", pressure_pa=1e5, seq=1))
    wd.observe_record(BaroSample(t_ns=MS, location="base", pressure_pa=1e5, seq=5))
    wd.set_connected("baro_base", False, "unplugged")
    (s,) = wd.check(2 * MS)
    assert s.state == "disconnected" and s.detail == "unplugged"
    wd.set_connected("baro_base", True)
    (s,) = wd.check(3 * MS)
    assert s.state == "gap" and "missed 3" in s.detail
    assert sensor_key(BaroSample(t_ns=0, location="tag", pressure_pa=1.0)) == "baro_tag"
