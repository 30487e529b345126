"""Serial sources end to end: encoders -> pseudo-terminal / loop:// -> reader thread -> parser.

No timing is asserted: the tests wait for the expected items with a generous deadline only so that a
bug fails the test instead of hanging it."""
from __future__ import annotations

import os
import random
import threading
import time

import pytest
import serial

from firmware_io.capture import CaptureRecord
from firmware_io.clock import ManualClock
from firmware_io.config import ConfigError, DeviceConfig
from firmware_io.corrupt import CorruptionParams, corrupt_stream
from firmware_io.parsers.tag_frame import TagEncoder
from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorStatus
from firmware_io.sources import DeviceDecoder, DeviceSet

DEADLINE_S = 20.0


def _epochs(n):
    for i in range(n):
        yield (RangeFrame(t_ns=0, ranges_m={str(k): 1.0 + k + i / 100.0 for k in range(4)}),
               BaroSample(t_ns=0, location="tag", pressure_pa=100000.0 + i, temp_c=22.0),
               ImuSample(t_ns=0, acc_mps2=(0.0, 0.0, 9.8), gyro_radps=(0.0, 0.0, 0.1), quat_wxyz=(1.0, 0.0, 0.0, 0.0)))


def _collect(devs, until, deadline_s=DEADLINE_S):
    got = []
    end = time.monotonic() + deadline_s
    while not until(got) and time.monotonic() < end:
        got.extend(devs.poll(timeout_s=0.05))
    return got


class StepClock(ManualClock):
    """A deterministic clock the reader thread can read: each reading is 1 ms after the last."""

    def __init__(self) -> None:
        super().__init__(0)
        self._lock = threading.Lock()

    def now_ns(self) -> int:
        with self._lock:
            self.advance_ns(1_000_000)
            return super().now_ns()


def test_tag_stream_through_a_pseudo_terminal_with_split_reads_and_replay_is_exact():
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        cfg = DeviceConfig(name="tag", port=path, baud=921600, protocol="tag", read_timeout_s=0.02)
        captured: list[CaptureRecord] = []
        enc = TagEncoder(prom_every=10)
        stream = b"".join(enc.encode(i * 50_000, *e) for i, e in enumerate(_epochs(40)))
        reads, _ = corrupt_stream(stream, random.Random(7), CorruptionParams(max_read=23))
        with DeviceSet([cfg], StepClock(), on_capture=captured.append) as devs:
            assert _collect(devs, lambda g: any(isinstance(x, SensorStatus) for _, x in g), 10)
            for r in reads:
                os.write(master, r)
            got = _collect(devs, lambda g: sum(isinstance(x, RangeFrame) for _, x in g) >= 40)
        ranges = [x for _, x in got if isinstance(x, RangeFrame)]
        baros = [x for _, x in got if isinstance(x, BaroSample)]
        imus = [x for _, x in got if isinstance(x, ImuSample)]
        assert [r.seq for r in ranges] == list(range(40))
        assert len(baros) == 40 and len(imus) == 40
        assert baros[-1].pressure_pa == pytest.approx(100039.0, abs=0.05)
        # the capture is every byte, and replaying it reproduces the records exactly (same t_ns too)
        assert b"".join(c.data for c in captured) == stream
        assert [c.seq for c in captured] == list(range(len(captured)))
        dec = DeviceDecoder([cfg])
        replayed = [x for c in captured for _, x in dec.ingest(c)]
        live = [x for _, x in got if not isinstance(x, SensorStatus)]
        assert [(type(x).__name__, x.t_ns, getattr(x, "seq", None)) for x in replayed] == \
               [(type(x).__name__, x.t_ns, getattr(x, "seq", None)) for x in live]
        assert [dict(x.ranges_m) for x in replayed if isinstance(x, RangeFrame)] == [dict(x.ranges_m) for x in ranges]
    finally:
        os.close(master)
        os.close(slave)


def test_reconnect_after_unplug_without_stopping():
    ports = []
    lock = threading.Lock()
    fail_next = {"n": 0}

    def factory(cfg):
        with lock:
            if fail_next["n"] > 0:
                fail_next["n"] -= 1
                raise serial.SerialException("no such device (unplugged)")
            p = serial.serial_for_url("loop://", timeout=cfg.read_timeout_s)
            ports.append(p)
            return p

    cfg = DeviceConfig(name="imu", port="loop://", baud=115200, protocol="jy901", read_timeout_s=0.02, reconnect_s=0.01)
    from firmware_io.parsers.jy901 import encode_imu_sample
    sample = ImuSample(t_ns=0, acc_mps2=(0.0, 0.0, 9.8), gyro_radps=(0.0, 0.0, 0.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0))
    with DeviceSet([cfg], StepClock(), serial_factory=factory) as devs:
        _collect(devs, lambda g: any(isinstance(x, SensorStatus) and x.state == "ok" for _, x in g))
        ports[0].write(encode_imu_sample(sample))
        got = _collect(devs, lambda g: any(isinstance(x, ImuSample) for _, x in g))
        assert sum(isinstance(x, ImuSample) for _, x in got) == 1
        # unplug: the port dies under the reader, and the first two reopen attempts fail
        fail_next["n"] = 2
        ports[0].close()
        got = _collect(devs, lambda g: [x.state for _, x in g if isinstance(x, SensorStatus)][-1:] == ["ok"])
        states = [x.state for _, x in got if isinstance(x, SensorStatus)]
        assert states == ["disconnected", "ok"]  # one outage report, however many failed attempts
        assert len(ports) == 2
        ports[1].write(encode_imu_sample(sample))
        got = _collect(devs, lambda g: any(isinstance(x, ImuSample) for _, x in g))
        assert sum(isinstance(x, ImuSample) for _, x in got) == 1
        src = devs.sources["imu"]
        assert src.connects == 2 and src.disconnects == 1


def test_device_config_validation_and_from_table():
    cfg = DeviceConfig.from_table("uwb", {"port": "/dev/ttyUSB0", "baud": 921600, "protocol": "nlink",
                                          "anchor_map": {"0": "A", "1": "B"}})
    assert cfg.byte_rate_bps == 92160.0 and cfg.stream_kwargs() == {"anchor_map": {"0": "A", "1": "B"}}
    for table in ({"port": "x", "baud": 9600, "protocol": "nmea"}, {"port": "x", "baud": 0, "protocol": "jy901"},
                  {"port": "x", "protocol": "jy901"}, {"port": "x", "baud": 9600, "protocol": "jy901", "bud": 1}):
        with pytest.raises(ConfigError):
            DeviceConfig.from_table("d", table)


class _ScriptedPort:
    """A port that delivers the given reads once each, then times out (returns b"") forever."""

    def __init__(self, reads, timeout_s):
        self._reads = list(reads)
        self._timeout_s = timeout_s
        self.in_waiting = 0

    def read(self, n):
        if self._reads:
            return self._reads.pop(0)
        time.sleep(self._timeout_s)
        return b""

    def close(self):
        pass


@pytest.mark.parametrize("decode", [True, False])
def test_decode_switch_hands_over_raw_captures_unparsed(decode):
    cfg = DeviceConfig(name="tag", port="scripted", baud=921600, protocol="tag", read_timeout_s=0.01)
    enc = TagEncoder(prom_every=5)
    frames = [enc.encode(i * 50_000, *e) for i, e in enumerate(_epochs(6))]
    # one byte first: read(1) returns it alone, then each frame is its own read (in_waiting is 0)
    reads = [frames[0][:1], frames[0][1:]] + frames[1:]
    captured: list[CaptureRecord] = []
    with DeviceSet([cfg], StepClock(), serial_factory=lambda c: _ScriptedPort(reads, c.read_timeout_s),
                   on_capture=captured.append, decode=decode) as devs:
        got = _collect(devs, lambda g: len(captured) >= len(reads))
    items = [x for _, x in got if not isinstance(x, SensorStatus)]
    assert b"".join(c.data for c in captured) == b"".join(frames)
    dec = DeviceDecoder([cfg])
    replayed = [x for c in captured for _, x in dec.ingest(c)]
    if decode:
        assert devs.decoder is not None
        assert [type(x).__name__ for x in items] == [type(x).__name__ for x in replayed]
        assert sum(isinstance(x, RangeFrame) for x in items) == 6
    else:
        # nothing parsed: every capture comes back itself, in order, next to the readers' statuses
        assert devs.decoder is None
        assert items == captured and all(dev == "tag" for dev, x in got if isinstance(x, CaptureRecord))
        assert sum(isinstance(x, RangeFrame) for x in replayed) == 6
    assert any(isinstance(x, SensorStatus) and x.state == "ok" for _, x in got)


def test_a_full_queue_drops_and_counts_chunks_without_blocking_the_reader():
    cfg = DeviceConfig(name="imu", port="scripted", baud=115200, protocol="jy901", read_timeout_s=0.01)
    port = _ScriptedPort([b"a", b"b", b"c"], cfg.read_timeout_s)
    devs = DeviceSet([cfg], StepClock(), serial_factory=lambda c: port, queue_size=1)
    with devs:
        end = time.monotonic() + DEADLINE_S
        while port._reads and time.monotonic() < end:  # nobody polls: the "connected" status fills the queue
            time.sleep(0.01)
    # stop() joined the reader, which had put (dropped) its last chunk before it looked at the stop flag
    assert devs.sources["imu"].dropped_chunks == 3
    assert [x.state for _, x in devs.poll()] == ["ok"]
