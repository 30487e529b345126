"""Simulated devices emit the bytes of the real protocols (parsed back to the scenario's records), outages
silence a port, and live devices over a pseudo-terminal deliver captures the same way."""
from __future__ import annotations

import os
import time

import numpy as np
import pytest

from firmware_io.capture import CaptureRecord
from firmware_io.clock import MonotonicClock
from firmware_io.records import BaroSample, ImuSample, RangeFrame, TruthSample
from firmware_io.sources import DeviceDecoder
from hrc_localizer.runtime.devices import LiveDevices, Outage, SimulatedDevices, simulated_device_configs


def _records():
    out = []
    for k in range(40):
        t = k * 50_000_000
        out.append(RangeFrame(t + 300_000, {"A": 3.0 + k * 1e-3, "B": 4.25, "C": 4.0, "D": 2.5}, seq=k))
        out.append(ImuSample(t + 100_000, (0.1, -9.8, 0.2), (0.01, 0.02, -0.03), (1.0, 0.0, 0.0, 0.0), seq=k))
        out.append(BaroSample(t + 200_000, "tag", 100887.0 + k * 0.1, 25.0, seq=k))
        out.append(BaroSample(t + 400_000, "base", 100879.0, 22.0, seq=k))
        out.append(TruthSample(t, (0.0, 0.0, 1.0)))
    return out


def _decode(caps, configs):
    dec = DeviceDecoder(configs)
    return [item for c in caps for _d, item in dec.ingest(c)]


def test_bytes_parse_back_to_the_records():
    dev = SimulatedDevices(_records(), ["A", "B", "C", "D"])
    caps, statuses = dev.poll(10**12)
    assert statuses == [] and {c.port for c in caps} == {"tag", "base"}
    assert all(isinstance(c.data, bytes) and c.data[0] == 0xA5 for c in caps)
    assert [c.t_ns for c in caps] == sorted(c.t_ns for c in caps)
    items = _decode(caps, dev.configs)
    ranges = [r for r in items if isinstance(r, RangeFrame)]
    assert len(ranges) == 40 and ranges[5].ranges_m["A"] == pytest.approx(3.005, abs=1e-9)
    assert all(r.t_ns >= 300_000 + k * 50_000_000 for k, r in enumerate(ranges))  # arrives after sampling
    tag = [b for b in items if isinstance(b, BaroSample) and b.location == "tag"]
    assert np.allclose([b.pressure_pa for b in tag], [100887.0 + k * 0.1 for k in range(40)], atol=0.05)
    imu = [s for s in items if isinstance(s, ImuSample)]
    assert len(imu) == 40 and imu[0].acc_mps2[1] == pytest.approx(-9.8, abs=0.01)
    assert len(dev.poll_truth(10**12)) == 40


def test_poll_returns_only_what_arrived():
    dev = SimulatedDevices(_records(), ["A", "B", "C", "D"])
    first, _ = dev.poll(60_000_000)
    assert first and all(c.t_ns <= 60_000_000 for c in first)
    rest, _ = dev.poll(10**12)
    assert all(c.t_ns > 60_000_000 for c in rest)


def test_outage_silences_one_port():
    o = Outage.parse("tag:0.5-1.0")
    dev = SimulatedDevices(_records(), ["A", "B", "C", "D"], outages=[o])
    caps, _ = dev.poll(10**12)
    assert not [c for c in caps if c.port == "tag" and 500_000_000 <= c.t_ns < 1_000_000_000]
    assert [c for c in caps if c.port == "base" and 500_000_000 <= c.t_ns < 1_000_000_000]
    with pytest.raises(ValueError):
        Outage.parse("tag:7-5")


def test_live_devices_over_a_pty():
    """Real serial path (pyserial on a pseudo-terminal): bytes written by a 'device' come back as captures."""
    from firmware_io.config import DeviceConfig
    from firmware_io.parsers.tag_frame import TagEncoder
    master, slave = os.openpty()
    try:
        cfg = DeviceConfig(name="tag", port=os.ttyname(slave), baud=921600, protocol="tag",
                           anchor_map={"0": "A", "1": "B", "2": "C", "3": "D"}, read_timeout_s=0.02)
        live = LiveDevices([cfg], MonotonicClock())
        live.start()
        statuses: list = []
        deadline = time.monotonic() + 5.0
        while not statuses and time.monotonic() < deadline:  # wait until the reader has opened the port
            statuses += live.poll(0)[1]
            time.sleep(0.01)
        assert statuses and statuses[0].state == "ok"
        enc = TagEncoder(anchor_map=dict(cfg.anchor_map))
        frames = b"".join(enc.encode(k * 50_000, ranges=RangeFrame(0, {"A": 3.0, "B": 4.0, "C": 4.5, "D": 2.0}))
                          for k in range(5))
        os.write(master, frames)
        got: list[CaptureRecord] = []
        deadline = time.monotonic() + 5.0
        while sum(len(c.data) for c in got) < len(frames) and time.monotonic() < deadline:
            caps, _ = live.poll(0)
            got += caps
            time.sleep(0.01)
        live.stop()
    finally:
        os.close(master)
        os.close(slave)
    assert b"".join(c.data for c in got) == frames
    ranges = [r for r in _decode(got, [cfg]) if isinstance(r, RangeFrame)]
    assert len(ranges) == 5 and ranges[0].ranges_m["B"] == 4.0


def test_device_configs_number_the_cell_anchors():
    tag, base = simulated_device_configs(["A", "B", "C", "D"])
    assert tag.protocol == "tag" and dict(tag.anchor_map) == {"0": "A", "1": "B", "2": "C", "3": "D"}
    assert base.protocol == "base"
