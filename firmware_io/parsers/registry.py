"""Every protocol firmware_io speaks, with the facts the rest of the system needs about it.

One `ProtocolSpec` per protocol name (the names `decode --protocol` and `DeviceConfig.protocol` accept):
where its parsers are, and what its records are to the watchdog (which sensor streams they feed, how
their sequence numbers wrap). Two factories per protocol: `make_parser` gives the frame-level parser
(what `decode` prints: one record per accepted frame), `make_stream` gives what the runtime consumes
(`ImuSample`, `BaroSample`, `RangeFrame`, assembled across frames where the protocol needs it). Parser
modules are imported lazily, so that using one protocol does not import every parser.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from firmware_io.errors import ParseError

LOCATION = "{location}"  # in `ProtocolSpec.streams`: the device's barometer location
DEFAULT_LOCATION = "tag"  # a bare barometer stream without a configured location is the tag's


@dataclass(frozen=True)
class ProtocolSpec:
    """One protocol.

    module          the parser module, under `firmware_io.parsers`
    frame_parser    class name of the frame-level parser (`make_parser`)
    stream_parser   class name of the record-level parser (`make_stream`)
    description     one line, for `decode --help`
    streams         the watchdog sensor streams its records feed (`uwb`, `imu`, `baro_tag`, `baro_base`);
                    `LOCATION` in a name stands for the device's configured barometer location
    seq_modulus     where the sequence number its records carry wraps (every stream of one protocol
                    is numbered by the same counter), or None when its records carry none
    """

    module: str
    frame_parser: str
    stream_parser: str
    description: str
    streams: tuple[str, ...]
    seq_modulus: int | None


SPECS: dict[str, ProtocolSpec] = {
    "jy901": ProtocolSpec("jy901", "Jy901Parser", "Jy901ImuStream", "WitMotion JY901 11-byte frames (IMU)",
                          streams=("imu",), seq_modulus=None),
    "ms5611": ProtocolSpec("ms5611_lines", "Ms5611LineParser", "Ms5611LineParser",
                           "MS5611 bridge lines $MSP/$MSD (raw D1/D2 + PROM)",
                           streams=("baro_" + LOCATION,), seq_modulus=1 << 16),
    "nlink": ProtocolSpec("nlink", "NlinkParser", "NlinkParser", "Nooploop LinkTrack NLink Tag_Frame0 / Node_Frame2",
                          streams=("uwb",), seq_modulus=None),
    "dwm1001-lec": ProtocolSpec("dwm1001", "LecParser", "LecParser", "Qorvo/Decawave DWM1001 shell 'lec' CSV lines",
                                streams=("uwb",), seq_modulus=None),
    "trek1000": ProtocolSpec("trek1000", "Trek1000Parser", "Trek1000Parser",
                             "Decawave TREK1000/EVK1000 'mc' range lines", streams=("uwb",), seq_modulus=1 << 8),
    "tag": ProtocolSpec("tag_frame", "TagFrameParser", "TagFrameParser",
                        "this project's tag frame: UWB + MS5611 + JY901, CRC-16",
                        streams=("uwb", "imu", "baro_tag"), seq_modulus=1 << 16),
    "base": ProtocolSpec("tag_frame", "BaseFrameParser", "BaseFrameParser", "this project's base barometer frame, CRC-16",
                         streams=("baro_base",), seq_modulus=1 << 16),
}

PROTOCOLS: tuple[str, ...] = tuple(SPECS)


def spec(protocol: str) -> ProtocolSpec:
    """The spec of `protocol` (raises `ParseError` naming the known protocols for an unknown name)."""
    try:
        return SPECS[protocol]
    except KeyError:
        raise ParseError(f"unknown protocol {protocol!r}; known: {', '.join(PROTOCOLS)}") from None


def describe(protocol: str) -> str:
    return spec(protocol).description


def streams_carried(protocol: str, location: str | None = None) -> tuple[str, ...]:
    """The watchdog streams a device speaking `protocol` feeds; `location` is a bare barometer's
    configured location ("tag" when None)."""
    return tuple(s.replace(LOCATION, location or DEFAULT_LOCATION) for s in spec(protocol).streams)


def sequence_modulus(protocol: str) -> int | None:
    """Where the sequence number of `protocol`'s records wraps, or None when they carry none."""
    return spec(protocol).seq_modulus


def _build(protocol: str, class_name: str, **kwargs: Any) -> Any:
    module = importlib.import_module(f"firmware_io.parsers.{spec(protocol).module}")
    return getattr(module, class_name)(**kwargs)


def make_parser(protocol: str, **kwargs: Any) -> Any:
    """The frame-level parser for `protocol` (raises `ParseError` for an unknown name)."""
    return _build(protocol, spec(protocol).frame_parser, **kwargs)


def make_stream(protocol: str, **kwargs: Any) -> Any:
    """The record-level stream for `protocol`: what a `Source` feeds in the runtime."""
    return _build(protocol, spec(protocol).stream_parser, **kwargs)
