"""Serial sources: one reader thread per port that only timestamps and enqueues; parsing happens on
the consumer's thread.

    reader thread (per device)            consumer thread (the runtime loop)
    --------------------------            ----------------------------------
    data = port.read(...)                 DeviceSet.poll()
    t_ns = clock.now_ns()                   -> CaptureRecord (to the capture sink, e.g. MCAP)
    queue.put(CaptureRecord(t_ns,           -> parser.feed(data, t_ns) -> records, parse errors
              name, seq, data))             -> SensorStatus from the readers (connect/disconnect)

Keeping the reader this thin means the receive time is taken right after the bytes arrive, the thread
never blocks on parsing or logging, and the consumer sees exactly the (t_ns, chunk) sequence that is
recorded: replaying the capture through `DeviceDecoder` reproduces every record bit for bit.

Unplug: a read or open that raises (`serial.SerialException`, `OSError`) closes the port, enqueues a
`SensorStatus(state="disconnected")`, and the thread retries opening every `reconnect_s` until it
succeeds (then "ok", detail "connected") or `stop()` is called. The process never stops for it.
`seq` counts chunks per port from 0 and keeps counting across reconnects.
"""
from __future__ import annotations

import queue
import threading
from typing import Any, Callable, Iterable

import serial

from firmware_io.capture import CaptureRecord
from firmware_io.clock import Clock
from firmware_io.config import DeviceConfig
from firmware_io.parsers.registry import make_stream
from firmware_io.records import SensorStatus

SerialFactory = Callable[[DeviceConfig], Any]
"""Opens a port for a config and returns an object with `read(n)`, `in_waiting`, `close()`."""


def open_serial(config: DeviceConfig) -> Any:
    """The default factory: `serial.serial_for_url` (accepts device paths and pyserial URLs)."""
    return serial.serial_for_url(config.port, baudrate=config.baud, timeout=config.read_timeout_s)


class SerialSource:
    """Reads one port on its own thread and puts `CaptureRecord`s and `SensorStatus`es on `out`.

    `clock` is injected (MonotonicClock live, ManualClock in tests). If `out` is full a chunk is dropped
    and counted in `dropped_chunks` (the reader must never block behind a stalled consumer)."""

    def __init__(self, config: DeviceConfig, clock: Clock, out: "queue.Queue[object]",
                 serial_factory: SerialFactory = open_serial) -> None:
        self.config = config
        self.clock = clock
        self.out = out
        self.factory = serial_factory
        self.seq = 0
        self.dropped_chunks = 0
        self.connects = 0
        self.disconnects = 0
        self._port: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def connected(self) -> bool:
        return self._port is not None

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError(f"source {self.config.name!r} already started")
        self._thread = threading.Thread(target=self._run, name=f"serial-{self.config.name}", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Ask the thread to end and wait for it (it wakes within `read_timeout_s`)."""
        self._stop.set()
        port = self._port
        if port is not None:
            try:
                port.cancel_read()  # POSIX pyserial: wake a blocked read at once
            except (AttributeError, OSError, serial.SerialException):
                pass
        if self._thread is not None:
            self._thread.join(timeout_s)

    def _status(self, state: str, detail: str) -> None:
        self._put(SensorStatus(t_ns=self.clock.now_ns(), sensor=self.config.name, state=state, detail=detail))

    def _put(self, item: object) -> None:
        try:
            self.out.put_nowait(item)
        except queue.Full:
            self.dropped_chunks += 1

    def _run(self) -> None:
        cfg = self.config
        outage_reported = False
        while not self._stop.is_set():
            try:
                port = self.factory(cfg)
            except (serial.SerialException, OSError, ValueError) as exc:
                if not outage_reported:
                    self.disconnects += 1
                    self._status("disconnected", f"cannot open {cfg.port}: {exc}")
                    outage_reported = True
                self._stop.wait(cfg.reconnect_s)
                continue
            self._port = port
            self.connects += 1
            outage_reported = False
            self._status("ok", f"connected to {cfg.port} at {cfg.baud} baud")
            try:
                self._read_loop(port)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial's posix read on a port closed under it
                if not self._stop.is_set():
                    self.disconnects += 1
                    outage_reported = True
                    self._status("disconnected", f"{cfg.port}: {exc}")
            finally:
                self._port = None
                try:
                    port.close()
                except (serial.SerialException, OSError):
                    pass
            if not self._stop.is_set():
                self._stop.wait(cfg.reconnect_s)

    def _read_loop(self, port: Any) -> None:
        cfg = self.config
        clock = self.clock
        while not self._stop.is_set():
            # read(1) blocks until a byte or the timeout; then take whatever else is already waiting
            data = port.read(1)
            if not data:
                continue
            waiting = port.in_waiting
            if waiting:
                data += port.read(min(waiting, cfg.read_size - 1))
            t_ns = clock.now_ns()
            self._put(CaptureRecord(t_ns=t_ns, port=cfg.name, seq=self.seq, data=bytes(data)))
            self.seq += 1


class DeviceDecoder:
    """The parsing half, shared by live runs and replay: one record-level stream per device.

    `ingest(record)` feeds one `CaptureRecord` to its device's stream and returns `(device, item)` pairs
    (records and `ParseErrorEvent`s)."""

    def __init__(self, configs: Iterable[DeviceConfig]) -> None:
        self.configs = {c.name: c for c in configs}
        self.streams = {name: make_stream(c.protocol, **c.stream_kwargs()) for name, c in self.configs.items()}

    def ingest(self, rec: CaptureRecord) -> list[tuple[str, object]]:
        stream = self.streams.get(rec.port)
        if stream is None:
            return []
        return [(rec.port, item) for item in stream.feed(rec.data, rec.t_ns)]


class DeviceSet:
    """All configured devices: their sources (threads) and, with `decode=True`, their decoders.

    `poll(timeout_s)` drains what the readers queued (waiting up to `timeout_s` for the first item) and
    returns `(device, item)` pairs in arrival order: records, `ParseErrorEvent`s and the readers'
    `SensorStatus`es. Every `CaptureRecord` is passed to `on_capture` before it is parsed, so the log
    holds the raw bytes in the order they were consumed. With `decode=False` nothing is parsed: each
    capture comes back itself, as `(device, CaptureRecord)`, for a consumer that parses with its own
    `DeviceDecoder` (the runtime loop, which shares its decoder with replay); `decoder` is then None."""

    def __init__(self, configs: Iterable[DeviceConfig], clock: Clock, *,
                 serial_factory: SerialFactory = open_serial,
                 on_capture: Callable[[CaptureRecord], None] | None = None, queue_size: int = 100_000,
                 decode: bool = True) -> None:
        configs = list(configs)
        names = [c.name for c in configs]
        if len(set(names)) != len(names):
            raise ValueError(f"device names must be unique: {names}")
        self.queue: "queue.Queue[object]" = queue.Queue(queue_size)
        self.decoder = DeviceDecoder(configs) if decode else None
        self.sources = {c.name: SerialSource(c, clock, self.queue, serial_factory) for c in configs}
        self.on_capture = on_capture

    def start(self) -> None:
        for s in self.sources.values():
            s.start()

    def stop(self) -> None:
        for s in self.sources.values():
            s.stop()

    def __enter__(self) -> "DeviceSet":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def poll(self, timeout_s: float = 0.0, max_items: int = 10_000) -> list[tuple[str, object]]:
        out: list[tuple[str, object]] = []
        try:
            item = self.queue.get(timeout=timeout_s) if timeout_s > 0 else self.queue.get_nowait()
        except queue.Empty:
            return out
        n = 0
        while True:
            if isinstance(item, CaptureRecord):
                if self.on_capture is not None:
                    self.on_capture(item)
                if self.decoder is None:
                    out.append((item.port, item))
                else:
                    out.extend(self.decoder.ingest(item))
            else:
                out.append((getattr(item, "sensor", "?"), item))
            n += 1
            if n >= max_items:
                break
            try:
                item = self.queue.get_nowait()
            except queue.Empty:
                break
        return out
