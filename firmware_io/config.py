"""Per-device configuration: which port, which baud rate, which protocol.

The cell-file parser builds one `DeviceConfig` per `[devices.<name>]` table (keys `port`, `baud`,
`protocol`, and the optional keys below); `DeviceConfig.from_table(name, table)` does that mapping and
validation in one place so the cell parser need not duplicate it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

from firmware_io.errors import ParseError
from firmware_io.parsers import registry
from firmware_io.parsers.registry import PROTOCOLS
from firmware_io.records import reduce_frozen

BITS_PER_BYTE_8N1 = 10.0  # start bit, 8 data bits, stop bit
# A USB-serial adapter holds a short packet up to its latency timer before the host sees it (FTDI's default
# timer is 16 ms; CP210x and CH340 deliver within a few ms): with the frame's own transmission time and the
# firmware's buffering, 20 ms bounds what a typical tag or barometer bridge adds unless it was measured.
DEFAULT_LATENCY_S = 0.020
MAX_LATENCY_S = 1.0  # a device slower than this cannot feed a safety loop with a 150 ms hand budget


class ConfigError(ParseError):
    """A device table that cannot be used (one-line message naming the device and key)."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class DeviceConfig:
    """One serial device.

    name         the device's name in the cell file; also the capture records' `port` and the prefix
                 of its status records
    port         a device path (`/dev/ttyUSB0`, `COM3`) or any pyserial URL (`loop://`, `socket://h:p`)
    baud         bits per second (8N1 assumed)
    protocol     one of `firmware_io.parsers.PROTOCOLS`
    location     for a bare `ms5611` stream: "tag" or "base" (tag and base frames know their own)
    anchor_map   device anchor id -> cell anchor name, for UWB protocols
    read_timeout_s   how long one blocking read waits before the reader loops (bounds stop latency)
    reconnect_s  pause between attempts to reopen a port that vanished
    read_size    the most bytes taken per read
    latency_s    time from a measurement to its bytes reaching the host (s): firmware buffering, the
                 frame's transmission, the USB-serial adapter's latency timer; the host receive time does
                 not show it, so the safety monitor adds it to the hand's age and reaction time

    Watchdog limits are per sensor stream (one tag port carries uwb, imu and baro_tag), not per port,
    so they live in `watchdog.WatchdogParams`, not here.
    """

    name: str
    port: str
    baud: int
    protocol: str
    location: str | None = None
    anchor_map: Mapping[str, str] = field(default_factory=dict)
    read_timeout_s: float = 0.05
    reconnect_s: float = 0.5
    read_size: int = 4096
    latency_s: float = DEFAULT_LATENCY_S

    __reduce__ = reduce_frozen

    def __post_init__(self) -> None:
        where = f"device {self.name!r}"
        if not isinstance(self.anchor_map, Mapping):
            raise ConfigError(f"{where}: anchor_map must be a table of device anchor id -> cell anchor id "
                              f"(e.g. {{ \"0\" = \"A\" }}), got {self.anchor_map!r}")
        bad = [(k, v) for k, v in self.anchor_map.items() if not isinstance(v, str) or not v]
        if bad:
            raise ConfigError(f"{where}: anchor_map values must be cell anchor ids (strings), got {bad[0][1]!r} "
                              f"for {bad[0][0]!r}")
        object.__setattr__(self, "anchor_map", MappingProxyType({str(k): v for k, v in self.anchor_map.items()}))
        if self.protocol not in PROTOCOLS:
            raise ConfigError(f"{where}: protocol {self.protocol!r} is not one of {', '.join(PROTOCOLS)}")
        if not _is_int(self.baud) or self.baud <= 0:
            raise ConfigError(f"{where}: baud must be a positive integer, got {self.baud!r}")
        if not isinstance(self.port, str) or not self.port:
            raise ConfigError(f"{where}: port must be a non-empty string")
        if self.location not in (None, "tag", "base"):
            raise ConfigError(f"{where}: location must be 'tag' or 'base', got {self.location!r}")
        if self.location is not None and not any(registry.LOCATION in s for s in registry.spec(self.protocol).streams):
            raise ConfigError(f"{where}: location applies only to a bare barometer (protocol ms5611); "
                              f"a {self.protocol!r} device knows where its sensors are")
        if self.anchor_map and "uwb" not in registry.spec(self.protocol).streams:
            raise ConfigError(f"{where}: anchor_map applies only to a device carrying UWB ranges, "
                              f"not to protocol {self.protocol!r}")
        for key, low, closed in (("read_timeout_s", 0.0, False), ("reconnect_s", 0.0, True),
                                 ("latency_s", 0.0, True)):
            v = getattr(self, key)
            if not _is_number(v) or not (v >= low if closed else v > low):
                raise ConfigError(f"{where}: {key} must be a number of seconds {'>=' if closed else '>'} {low:g}, "
                                  f"got {v!r}")
        if self.latency_s > MAX_LATENCY_S:
            raise ConfigError(f"{where}: latency_s must be a number of seconds in [0, {MAX_LATENCY_S}], "
                              f"got {self.latency_s!r}")
        if not _is_int(self.read_size) or self.read_size <= 0:
            raise ConfigError(f"{where}: read_size must be a positive integer (bytes), got {self.read_size!r}")

    @classmethod
    def from_table(cls, name: str, table: Mapping[str, Any]) -> "DeviceConfig":
        """Build from a `[devices.<name>]` table; unknown keys are an error (a typo must not pass)."""
        known = {f for f in cls.__dataclass_fields__ if f != "name"}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ConfigError(f"device {name!r}: unknown key(s) {', '.join(unknown)}")
        for key in ("port", "baud", "protocol"):
            if key not in table:
                raise ConfigError(f"device {name!r}: missing key {key!r}")
        return cls(name=name, **dict(table))

    @property
    def byte_rate_bps(self) -> float:
        """Line capacity in bytes/s (8N1: 10 bits per byte)."""
        return self.baud / BITS_PER_BYTE_8N1

    @property
    def streams(self) -> tuple[str, ...]:
        """The watchdog sensor streams this device feeds (`uwb`, `imu`, `baro_tag`, `baro_base`)."""
        return registry.streams_carried(self.protocol, self.location)

    @property
    def sequence_modulus(self) -> int | None:
        """Where the sequence number of this device's records wraps (None: they carry none)."""
        return registry.sequence_modulus(self.protocol)

    def stream_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for `parsers.registry.make_stream(self.protocol, ...)`: the anchor map for a
        protocol carrying UWB ranges, the location for a bare barometer."""
        carried = registry.spec(self.protocol).streams
        if "uwb" in carried:
            return {"anchor_map": dict(self.anchor_map)}
        if any(registry.LOCATION in s for s in carried):
            return {"location": self.location or registry.DEFAULT_LOCATION}
        return {}
