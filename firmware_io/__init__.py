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
]
