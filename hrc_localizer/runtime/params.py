"""Runtime parameters, read once at the composition root and written into every recording (its run spec).

All times are integer nanoseconds unless a name says otherwise.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

MONITOR_PERIOD_NS = 1_000_000      # 1 kHz: the Panda's control rate
LOCALIZER_PERIOD_NS = 50_000_000   # 20 Hz: the sensor rate (paper Table I)
MONITOR_MOTIONS = ("outlook", "nominal")


@dataclass(frozen=True)
class RuntimeParams:
    """How the cell loop runs.

    monitor_period_ns / localizer_period_ns: the two fixed rates (absolute deadlines t0 + k * period).
    flush_period_ns: the recording is flushed at least this often in loop time (crash-safe up to it).
    scene_period_ns: Foxglove display topics (scene, transforms) are published this often; 0 disables.
    localizer_phase_ns: the localizer ticks at k * localizer_period + this: the tag samples on its own 20 Hz
        epoch and its frame needs ~1 ms on the wire plus host jitter, so a tick a few ms after the epoch
        sees that epoch's frame instead of the previous one (smaller input age, smaller Z_d).
    scene_slot_ns: the scene is built this long after a localizer tick, in its own 1 kHz slot, so the
        display work does not stretch the localizer tick.
    spin_ns: realtime mode sleeps until this long before a deadline and spins the rest.
    max_bytes: rotate the recording into a new part once a part exceeds this many bytes (0: never).
    chunk_bytes: MCAP chunk size (smaller chunks: cheaper finalisation, spread over the run).
    record_buffer_bytes: how far the recording may fall behind the loop (bytes queued for the writer process,
        beyond the pipe's own 64 KiB) before a realtime or live run drops log records (`recording.Recorder`).
        4 MiB absorbs ~9 s of a stalled writer at the ~0.45 MB/s a run sends it (task1, task3, arm1 with the
        scene); a simulated run waits for the writer instead.
    uwb_stale_ns / baro_stale_ns / imu_stale_ns: watchdog staleness limits per sensor stream.
    monitor_motion: what the safety monitor is told about the robot program's motion: "outlook", the
        player's `MotionOutlook` (the path ahead, the scale's state and ramp, the stop being played: what the
        S_p / player agreement of docs/robot_bridge.md is proven for), or "nominal", the bare joint velocity
        at scale 1 here (what every run before run-spec version 3 passed; kept so their recordings replay).
    """

    monitor_period_ns: int = MONITOR_PERIOD_NS
    localizer_period_ns: int = LOCALIZER_PERIOD_NS
    localizer_phase_ns: int = 5_000_000
    flush_period_ns: int = 1_000_000_000
    scene_period_ns: int = 100_000_000
    scene_slot_ns: int = 2_000_000
    spin_ns: int = 250_000
    max_bytes: int = 0
    chunk_bytes: int = 256 * 1024
    record_buffer_bytes: int = 4 * 1024 * 1024
    uwb_stale_ns: int = 150_000_000
    baro_stale_ns: int = 250_000_000
    imu_stale_ns: int = 250_000_000
    monitor_motion: str = "outlook"

    def __post_init__(self) -> None:
        if self.monitor_motion not in MONITOR_MOTIONS:
            raise ValueError(f"RuntimeParams: monitor_motion must be one of {MONITOR_MOTIONS}, got {self.monitor_motion!r}")
        if self.monitor_period_ns <= 0 or self.localizer_period_ns <= 0:
            raise ValueError("RuntimeParams: periods must be positive")
        if self.localizer_period_ns % self.monitor_period_ns:
            raise ValueError("RuntimeParams: the localizer period must be a multiple of the monitor period")
        if not 0 <= self.localizer_phase_ns < self.localizer_period_ns or self.localizer_phase_ns % self.monitor_period_ns:
            raise ValueError("RuntimeParams: the localizer phase must be a multiple of the monitor period below the localizer period")
        if self.record_buffer_bytes <= 0:
            raise ValueError("RuntimeParams: record_buffer_bytes must be positive")
        if self.scene_period_ns and self.scene_period_ns % self.monitor_period_ns:
            raise ValueError("RuntimeParams: the scene period must be a multiple of the monitor period")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
