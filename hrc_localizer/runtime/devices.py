"""Device front ends of the loop: bytes in, `CaptureRecord`s out, parsed by firmware_io's `DeviceDecoder`.

Every kind answers `poll(now_ns) -> (items, statuses)`: what arrived up to `now_ns` (in arrival order) and
the sources' connection statuses. Items are chunks of bytes (`CaptureRecord`: the loop logs each to
`/raw/<port>` and parses it, so simulated and live runs share the parsing path and replay re-parses the same
bytes) or, for a log-driven run, parsed sensor records (logged on `/sensors/*` and fed to the front end).

* `SimulatedDevices`: the scenario's records turned back into the bytes the tag and the base-barometer
  microcontrollers would send (`TagEncoder` / `BaseEncoder`: one tag frame per 20 Hz epoch carrying the
  epoch's ranges, tag barometer and IMU; one base frame per base-barometer sample). A frame arrives when
  its last sample was taken plus its transmission time at the port's baud rate. Truth samples (not bytes)
  come out of `poll_truth`. `outages` silence a port over time windows (fail-safe tests, `--fault`).
* `LogDevices`: the records of a CSV sensor log (`run --log`), each arriving at its own time (the log's
  time shifted so that its first record is at loop time 0); truth columns come out of `poll_truth`.
* `LiveDevices`: the cell's `[devices]` on real serial ports through `firmware_io.sources.DeviceSet`
  (reader threads timestamp with the loop's clock; the loop thread parses).
"""
from __future__ import annotations

import bisect
import math
import dataclasses
from dataclasses import dataclass
from typing import Iterable, Sequence

from firmware_io.capture import CaptureRecord
from firmware_io.config import DeviceConfig
from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorStatus, TruthSample

SIM_BAUD = 921_600
TAG_PORT = "tag"
BASE_PORT = "base"


def simulated_device_configs(anchor_ids: Sequence[str]) -> tuple[DeviceConfig, ...]:
    """The simulated tag (protocol `tag`, anchors numbered 0.. in cell order) and base barometer."""
    amap = {str(i): a for i, a in enumerate(anchor_ids)}
    # latency 0: a simulated frame arrives at its last sample plus its transmission time, there is no adapter
    return (DeviceConfig(name=TAG_PORT, port="sim://tag", baud=SIM_BAUD, protocol="tag", anchor_map=amap,
                         latency_s=0.0),
            DeviceConfig(name=BASE_PORT, port="sim://base", baud=SIM_BAUD, protocol="base", latency_s=0.0))


@dataclass(frozen=True)
class Outage:
    """Port `port` delivers nothing for loop times in [start_ns, end_ns)."""

    port: str
    start_ns: int
    end_ns: int

    @classmethod
    def parse(cls, text: str) -> "Outage":
        """`PORT:START_S-END_S`, e.g. `tag:5-7`."""
        try:
            port, span = text.split(":", 1)
            a, b = span.split("-", 1)
            start, end = float(a), float(b)
        except ValueError:
            raise ValueError(f"fault {text!r}: expected PORT:START_S-END_S, e.g. tag:5-7") from None
        if not (math.isfinite(end) and end > start >= 0):
            raise ValueError(f"fault {text!r}: need 0 <= START < END, both finite (seconds)")
        return cls(port, int(round(start * 1e9)), int(round(end * 1e9)))


class SimulatedDevices:
    """Bytes of the simulated tag and base barometer for a time-ordered record stream (see module doc).

    `records`: firmware_io records (RangeFrame, ImuSample, BaroSample tag/base, TruthSample), times in ns.
    `epoch_ns`: the tag's sampling period (one tag frame per epoch). Deterministic: no randomness here.
    """

    def __init__(self, records: Iterable[object], anchor_ids: Sequence[str], epoch_ns: int = 50_000_000,
                 outages: Sequence[Outage] = (), baud: int = SIM_BAUD) -> None:
        from firmware_io.parsers.tag_frame import BaseEncoder, TagEncoder

        self.configs = simulated_device_configs(anchor_ids)
        ports = {c.name for c in self.configs}
        for o in outages:
            if o.port not in ports:
                raise ValueError(f"fault on port {o.port!r}: the simulated ports are {', '.join(sorted(ports))}")
        amap = dict(self.configs[0].anchor_map)
        tag_enc, base_enc = TagEncoder(anchor_map=amap), BaseEncoder()
        epochs: dict[int, dict[str, object]] = {}
        base: list[BaroSample] = []
        truth: list[TruthSample] = []
        extra = 0
        for r in records:
            if isinstance(r, TruthSample):
                truth.append(r)
            elif isinstance(r, BaroSample) and r.location == "base":
                base.append(r)
            elif isinstance(r, (RangeFrame, ImuSample, BaroSample)):
                k = (r.t_ns + epoch_ns // 2) // epoch_ns
                slot = epochs.setdefault(k, {})
                kind = "ranges" if isinstance(r, RangeFrame) else "imu" if isinstance(r, ImuSample) else "baro"
                if kind in slot:  # a second sample of a kind in one epoch (odd rates): a frame of its own
                    epochs[("x", extra)] = {kind: r}  # type: ignore[index]
                    extra += 1
                    continue
                slot[kind] = r
        caps: list[tuple[int, int, str, bytes]] = []
        order = 0

        def tx_ns(n: int) -> int:
            return (n * 10 * 1_000_000_000 + baud - 1) // baud

        for key in sorted(epochs, key=lambda k: (min(getattr(v, "t_ns") for v in epochs[k].values()), str(k))):
            slot = epochs[key]
            t_last = max(getattr(v, "t_ns") for v in slot.values())
            t_first = min(getattr(v, "t_ns") for v in slot.values())
            data = tag_enc.encode(t_first // 1000, ranges=slot.get("ranges"), baro=slot.get("baro"), imu=slot.get("imu"))
            caps.append((t_last + tx_ns(len(data)), order, TAG_PORT, data))
            order += 1
        for b in base:
            data = base_enc.encode(b.t_ns // 1000, baro=b)
            caps.append((b.t_ns + tx_ns(len(data)), order, BASE_PORT, data))
            order += 1
        caps.sort()
        seqs = {TAG_PORT: 0, BASE_PORT: 0}
        self._caps: list[CaptureRecord] = []
        for t, _o, port, data in caps:
            if any(o.port == port and o.start_ns <= t < o.end_ns for o in outages):
                continue
            self._caps.append(CaptureRecord(t, port, seqs[port], data))
            seqs[port] += 1
        self._cap_t = [c.t_ns for c in self._caps]
        self._truth = truth
        self._truth_t = [t.t_ns for t in truth]
        self._i = 0
        self._j = 0

    @property
    def end_ns(self) -> int:
        """Arrival time of the last chunk."""
        return self._cap_t[-1] if self._cap_t else 0

    def poll(self, now_ns: int) -> tuple[list[CaptureRecord], list[SensorStatus]]:
        k = bisect.bisect_right(self._cap_t, now_ns, lo=self._i)
        out = self._caps[self._i:k]
        self._i = k
        return out, []

    def poll_truth(self, now_ns: int) -> list[TruthSample]:
        k = bisect.bisect_right(self._truth_t, now_ns, lo=self._j)
        out = self._truth[self._j:k]
        self._j = k
        return out

    def start(self) -> None:
        pass

    def stop(self) -> None:
        pass


class LogDevices:
    """The records of a sensor log (`SensorLog.records`, time-ordered, truth included) delivered at their own
    times, shifted by `origin_ns` (the log time that becomes loop time 0)."""

    def __init__(self, records: Sequence[object], origin_ns: int) -> None:
        shifted = [dataclasses.replace(r, t_ns=r.t_ns - origin_ns) for r in records]
        self._records = [r for r in shifted if not isinstance(r, TruthSample)]
        self._truth = [r for r in shifted if isinstance(r, TruthSample)]
        self._t = [r.t_ns for r in self._records]
        self._truth_t = [r.t_ns for r in self._truth]
        self._i = self._j = 0

    @property
    def end_ns(self) -> int:
        """Loop time of the last sensor record."""
        return self._t[-1] if self._t else 0

    def poll(self, now_ns: int) -> tuple[list[object], list[SensorStatus]]:
        k = bisect.bisect_right(self._t, now_ns, lo=self._i)
        out, self._i = self._records[self._i:k], k
        return out, []

    def poll_truth(self, now_ns: int) -> list[TruthSample]:
        k = bisect.bisect_right(self._truth_t, now_ns, lo=self._j)
        out, self._j = self._truth[self._j:k], k
        return out

    def start(self) -> None:
        pass

    def stop(self) -> None:
        pass


class LiveDevices:
    """The cell's serial devices (`[devices.<name>]` tables) through `firmware_io.sources.DeviceSet`.

    Reader threads timestamp chunks with `clock` (the loop's clock, so receive times and tick times share
    one time base); `poll` drains their queue without blocking and returns the captures (to be logged and
    parsed by the loop) and the sources' connect/disconnect statuses."""

    def __init__(self, configs: Sequence[DeviceConfig], clock, serial_factory=None) -> None:
        from firmware_io.sources import DeviceSet, open_serial

        self.configs = tuple(configs)
        self._captures: list[CaptureRecord] = []
        # The loop parses with its own DeviceDecoder (shared with replay): keep DeviceSet from parsing twice.
        self._set = DeviceSet(self.configs, clock, serial_factory=serial_factory or open_serial,
                              on_capture=self._captures.append, decode=False)

    def start(self) -> None:
        self._set.start()

    def stop(self) -> None:
        self._set.stop()

    def poll(self, now_ns: int) -> tuple[list[CaptureRecord], list[SensorStatus]]:
        statuses = [item for _name, item in self._set.poll(0.0) if isinstance(item, SensorStatus)]
        caps, self._captures[:] = list(self._captures), []
        return caps, statuses

    def poll_truth(self, now_ns: int) -> list[TruthSample]:
        return []


@dataclass(frozen=True)
class LiveDeviceSpec:
    """The cell's serial devices, not yet opened: a run hands this to the localizer process, which opens
    them (`open`) on the loop's time base when the loop starts (ports and reader threads do not pickle)."""

    configs: tuple[DeviceConfig, ...]

    def open(self, clock) -> LiveDevices:
        return LiveDevices(self.configs, clock)
