"""Per-device configuration: which port, which baud rate, which protocol.

The cell-file parser builds one `DeviceConfig` per `[devices.<name>]` table (keys `port`, `baud`,
`protocol`, and the optional keys below); `DeviceConfig.from_table(name, table)` does that mapping and
validation in one place so the cell parser need not duplicate it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

from firmware_io.records import reduce_frozen
from typing import Any, Mapping

from firmware_io.errors import ParseError
from firmware_io.parsers.registry import PROTOCOLS

BARO_PROTOCOLS = ("ms5611",)
UWB_PROTOCOLS = ("nlink", "dwm1001-lec", "trek1000", "tag")


class ConfigError(ParseError):
    """A device table that cannot be used (one-line message naming the device and key)."""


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

    __reduce__ = reduce_frozen

    def __post_init__(self) -> None:
        object.__setattr__(self, "anchor_map", MappingProxyType({str(k): str(v) for k, v in dict(self.anchor_map).items()}))
        where = f"device {self.name!r}"
        if self.protocol not in PROTOCOLS:
            raise ConfigError(f"{where}: protocol {self.protocol!r} is not one of {', '.join(PROTOCOLS)}")
        if not isinstance(self.baud, int) or isinstance(self.baud, bool) or self.baud <= 0:
            raise ConfigError(f"{where}: baud must be a positive integer, got {self.baud!r}")
        if not isinstance(self.port, str) or not self.port:
            raise ConfigError(f"{where}: port must be a non-empty string")
        if self.location not in (None, "tag", "base"):
            raise ConfigError(f"{where}: location must be 'tag' or 'base', got {self.location!r}")
        if self.read_timeout_s <= 0 or self.reconnect_s < 0 or self.read_size <= 0:
            raise ConfigError(f"{where}: read_timeout_s and read_size must be > 0, reconnect_s >= 0")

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
        return self.baud / 10.0

    def stream_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for `parsers.registry.make_stream(self.protocol, ...)`."""
        if self.protocol in ("nlink", "dwm1001-lec", "trek1000", "tag"):
            return {"anchor_map": dict(self.anchor_map)}
        if self.protocol == "ms5611":
            return {"location": self.location or "tag"}
        return {}
