"""Protocol name -> parser factory: the names `decode --protocol` and `DeviceConfig.protocol` accept.

Factories import their module lazily so that using one protocol does not import every parser.
Two factories per protocol: `make_parser` gives the frame-level parser (what `decode` prints: one record
per accepted frame), `make_stream` gives what the runtime consumes (`ImuSample`, `BaroSample`,
`RangeFrame`, assembled across frames where the protocol needs it).
"""
from __future__ import annotations

import importlib
from typing import Any

from firmware_io.errors import ParseError

# name -> (module, frame-level class, record-level class, one-line description)
_TABLE: dict[str, tuple[str, str, str, str]] = {
    "jy901": ("jy901", "Jy901Parser", "Jy901ImuStream", "WitMotion JY901 11-byte frames (IMU)"),
    "ms5611": ("ms5611_lines", "Ms5611LineParser", "Ms5611LineParser", "MS5611 bridge lines $MSP/$MSD (raw D1/D2 + PROM)"),
    "nlink": ("nlink", "NlinkParser", "NlinkParser", "Nooploop LinkTrack NLink Tag_Frame0 / Node_Frame2"),
    "dwm1001-lec": ("dwm1001", "LecParser", "LecParser", "Qorvo/Decawave DWM1001 shell 'lec' CSV lines"),
    "trek1000": ("trek1000", "Trek1000Parser", "Trek1000Parser", "Decawave TREK1000/EVK1000 'mc' range lines"),
    "tag": ("tag_frame", "TagFrameParser", "TagFrameParser", "this project's tag frame: UWB + MS5611 + JY901, CRC-16"),
    "base": ("tag_frame", "BaseFrameParser", "BaseFrameParser", "this project's base barometer frame, CRC-16"),
}

PROTOCOLS: tuple[str, ...] = tuple(_TABLE)


def describe(protocol: str) -> str:
    return _TABLE[protocol][3]


def _build(protocol: str, which: int, **kwargs: Any) -> Any:
    try:
        entry = _TABLE[protocol]
    except KeyError:
        raise ParseError(f"unknown protocol {protocol!r}; known: {', '.join(PROTOCOLS)}") from None
    module = importlib.import_module(f"firmware_io.parsers.{entry[0]}")
    return getattr(module, entry[which])(**kwargs)


def make_parser(protocol: str, **kwargs: Any) -> Any:
    """The frame-level parser for `protocol` (raises `ParseError` for an unknown name)."""
    return _build(protocol, 1, **kwargs)


def make_stream(protocol: str, **kwargs: Any) -> Any:
    """The record-level stream for `protocol`: what a `Source` feeds in the runtime."""
    return _build(protocol, 2, **kwargs)
