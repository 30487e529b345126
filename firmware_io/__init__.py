"""What the hardware says: sample records, sans-I/O parsers, serial sources, clocks and watchdogs.

This package is a leaf: it imports nothing else of this project and knows nothing about positions.
"""
from firmware_io.records import (
    BaroSample,
    ImuSample,
    RangeFrame,
    SensorStatus,
    TruthSample,
    SensorRecord,
)
from firmware_io.clock import Clock, ManualClock, MonotonicClock
from firmware_io.errors import ParseError, ParseErrorEvent
from firmware_io.config import DeviceConfig
from firmware_io.capture import CaptureRecord
from firmware_io.watchdog import Watchdog, WatchdogParams

# Serial sources (`firmware_io.sources`: SerialSource, DeviceSet, DeviceDecoder) import pyserial and
# start threads; import them explicitly where the runtime needs them.

__all__ = [
    "BaroSample",
    "ImuSample",
    "RangeFrame",
    "SensorStatus",
    "TruthSample",
    "SensorRecord",
    "Clock",
    "ManualClock",
    "MonotonicClock",
    "ParseError",
    "ParseErrorEvent",
    "DeviceConfig",
    "CaptureRecord",
    "Watchdog",
    "WatchdogParams",
]
