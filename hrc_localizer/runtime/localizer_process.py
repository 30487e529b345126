"""The 20 Hz localizer beside the 1 kHz loop: devices + `LocalizerStage`, run inline or in a child process.

The loop asks for localizer tick j at loop time `now` (`request`) in tick j's slot, right after that slot's
monitor tick, and takes its result (`result`) at the start of a later monitor tick: from then on the
monitor uses the new hand observation, and the tick's messages (raw bytes, sensors, truth, estimate,
status, in pipeline order) go to the recording at that point of the file. In simulated mode the result is
taken at the next millisecond, so a run is the same whether the localizer runs inline or in the process;
in the process, the 20 Hz work (parsing, the estimator, ONNX Runtime) does not hold up the 1 kHz thread.

* `InlineLocalizer`: the tick runs inside `request`, in the loop's thread (tests, and the reference).
* `LocalizerProcess`: the tick runs in a child process (`python -m hrc_localizer.runtime.localizer_process`:
  a fresh interpreter, no forked ONNX Runtime threads; pickles over a socket pair). Simulated mode: the
  loop's schedule is known in advance (tick j at j * period + phase, never missed), so the process is asked
  for the next `lookahead` ticks ahead and the loop waits only when it catches up; `request` checks that
  the real request matches the one sent ahead. Realtime mode: nothing is sent ahead; `result(block=False)`
  returns None until the tick is done, and the loop keeps the previous hand observation meanwhile (it
  ages, the monitor accounts for that).

A failure in the child (an exception, or the process gone) raises `LocalizerError` in the loop, as an
exception of the inline stage does.
"""
from __future__ import annotations

import time
import traceback
from collections import deque
from dataclasses import dataclass

from firmware_io.capture import CaptureRecord
from hrc_localizer.runtime import topics as T


class LocalizerError(RuntimeError):
    """The localizer process failed; the message carries its traceback."""


@dataclass
class LocalizerTick:
    """What localizer tick j produced at loop time t_ns: the monitor's hand observation, the estimate,
    the messages to record (topic, log_time_ns, publish_time_ns, JSON bytes) in pipeline order, the truth
    samples polled (t_ns, p_m), the tick's duration (wall ns, where it ran) and the watchdog's state per
    sensor stream."""

    j: int
    t_ns: int
    hand: object
    estimate: object
    messages: list
    truth: list
    duration_ns: int
    sensors: dict


class _Runner:
    """One localizer tick: poll the devices, feed the stage, tick it; collects what the stage emits
    (nothing when `record` is False: a headless run keeps no messages, so none is built: the stage gets
    no `emit`)."""

    def __init__(self, devices, make_stage, record: bool = True) -> None:
        self.devices = devices
        self._started = False
        self._record = record
        self._messages: list = []
        self.stage = make_stage(self._emit if record else None)

    def start(self, origin_ns: int) -> None:
        """The loop starts: devices not yet open (`LiveDeviceSpec`) open on its time base (loop time 0 =
        CLOCK_MONOTONIC `origin_ns`, the same in every process), then start."""
        if hasattr(self.devices, "open"):
            from firmware_io.clock import MonotonicClock
            from hrc_localizer.runtime.timing import LoopClock
            self.devices = self.devices.open(LoopClock(MonotonicClock(), origin_ns))
        self.devices.start()
        self._started = True

    def stop(self) -> None:
        if self._started:
            self.devices.stop()
            self._started = False

    def _emit(self, topic: str, log_time_ns: int, publish_time_ns: int, msg) -> None:
        # /runtime/status stays a dict: the loop fills in its deadline counts when it takes the result
        data = msg if topic == T.STATUS else T.message_bytes(topic, msg)
        self._messages.append((topic, log_time_ns, publish_time_ns, data))

    def tick(self, j: int, now: int) -> LocalizerTick:
        w0 = time.perf_counter_ns()
        stage, devices = self.stage, self.devices
        items, statuses = devices.poll(now)
        for st in statuses:
            stage.source_status(now, st)
        for item in items:  # device bytes, or the parsed records of a log-driven run
            if isinstance(item, CaptureRecord):
                stage.capture(now, item)
            else:
                stage.record(now, item)
        truth = []
        for s in devices.poll_truth(now):
            if self._record:
                self._emit(T.TRUTH, now, s.t_ns, T.truth_msg(s))
            truth.append((s.t_ns, s.p_m))
        stage.tick(now)
        messages, self._messages = self._messages, []
        return LocalizerTick(j, now, stage.hand, stage.estimate, messages, truth, time.perf_counter_ns() - w0,
                             {s.sensor: s.state for s in stage.statuses})


def _with_loop_counts(res: LocalizerTick, misses: dict, late: dict) -> LocalizerTick:
    """The loop's deadline counts at the request go into the tick's /runtime/status (a dict: the recorder
    encodes it)."""
    for topic, _lt, _pt, msg in res.messages:
        if topic == T.STATUS:
            msg["deadline_misses"], msg["late_ticks"] = dict(misses), dict(late)
    return res


class InlineLocalizer:
    """The localizer in the loop's thread. `make_stage(emit)` builds the stage (a `LocalizerStage`);
    `record` False drops its messages (headless runs)."""

    def __init__(self, devices, make_stage, record: bool = True) -> None:
        self._runner = _Runner(devices, make_stage, record)
        self._done: deque[LocalizerTick] = deque()

    @property
    def pending(self) -> int:
        return len(self._done)

    def start(self, origin_ns: int = 0) -> None:
        self._runner.start(origin_ns)

    def request(self, j: int, now: int, misses: dict, late: dict) -> None:
        self._done.append(_with_loop_counts(self._runner.tick(j, now), misses, late))

    def result(self, block: bool = True) -> LocalizerTick | None:
        return self._done.popleft() if self._done else None

    def close(self) -> None:
        self._runner.stop()


def _child(conn) -> None:
    """The child process: build the stage from the run spec's metadata (what the recording holds and
    replay reads back), then answer tick requests in order until told to stop."""
    from hrc_localizer.runtime import compose
    from hrc_localizer.runtime.spec import RunSpec
    try:
        metadata, devices = conn.recv()
        spec = RunSpec.from_metadata(metadata)
        runner = _Runner(devices, lambda emit: compose.build_localizer(spec, emit))
        conn.send(("ready", None))
        try:
            while True:
                req = conn.recv()
                if req is None:
                    break
                if req[0] == "start":
                    runner.start(req[1])
                    continue
                res = runner.tick(*req[1:])
                res.hand = _hand_fields(res.hand)  # plain values: rebuilt (frozen, read-only) in the loop's process
                conn.send(("tick", res))
        finally:
            runner.stop()
    except EOFError:  # the loop's process is gone
        pass
    except Exception:  # noqa: BLE001 - reported to the loop, which raises it
        try:
            conn.send(("error", traceback.format_exc()))
        except OSError:
            pass
    finally:
        conn.close()


def _hand_fields(h) -> tuple | None:
    return None if h is None else (h.t_ns, h.p_m.tolist(), h.cov_m2.tolist(), h.age_ns, h.status)


class LocalizerProcess:
    """The localizer in a child process, built from the run's `spec` (a `RunSpec`) on its `devices`;
    `schedule` = (period_ns, phase_ns, end_ns) in simulated mode (requests go out `lookahead` ticks
    ahead), None in realtime mode. The child starts at once; `wait_ready` waits until it has built its
    stage (model loading is setup, not loop time)."""

    lookahead = 4

    def __init__(self, spec, devices, schedule: tuple[int, int, int] | None = None) -> None:
        import socket
        import subprocess
        import sys
        from multiprocessing.connection import Connection
        mine, theirs = socket.socketpair()
        self._proc = subprocess.Popen([sys.executable, "-m", "hrc_localizer.runtime.localizer_process",
                                       str(theirs.fileno())], pass_fds=(theirs.fileno(),))
        theirs.close()
        self._conn = Connection(mine.detach())
        self._post((spec.to_metadata(), devices))
        self._schedule = schedule
        self._sent: deque[list] = deque()    # [j, t_ns, (misses, late) once requested]: results not yet taken
        self._next_ahead = 0                 # simulated mode: the next tick index not yet sent
        self.pending = 0                     # requests the loop made whose results it has not taken yet

    @property
    def pid(self) -> int:
        return self._proc.pid

    def wait_ready(self, timeout_s: float = 120.0) -> "LocalizerProcess":
        self._receive(timeout_s, expect="ready")
        if self._schedule is not None:
            self._send_ahead(0)
        return self

    def _receive(self, timeout_s: float | None, expect: str):
        if timeout_s is not None and not self._conn.poll(timeout_s):
            raise LocalizerError(f"the localizer process did not answer within {timeout_s:g} s")
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            self._wait(1.0)
            raise LocalizerError(f"the localizer process ended (exit code {self._proc.returncode})") from None
        if kind == "error":
            raise LocalizerError(f"the localizer process failed:\n{payload}")
        if kind != expect:
            raise LocalizerError(f"the localizer process answered {kind!r}, expected {expect!r}")
        return payload

    def start(self, origin_ns: int = 0) -> None:
        """The loop starts now: loop time 0 is CLOCK_MONOTONIC `origin_ns` (live devices open on it)."""
        self._post(("start", int(origin_ns)))

    def _post(self, message) -> None:
        """Send to the child; a child that is gone (killed, crashed) is an internal failure, not bad input."""
        try:
            self._conn.send(message)
        except OSError as exc:  # BrokenPipeError, ConnectionResetError: the child's end is closed
            self._wait(1.0)
            raise LocalizerError(f"the localizer process is gone (exit code {self._proc.returncode}; sending to "
                                 f"it: {type(exc).__name__}): an internal failure of the run") from None

    def _send(self, j: int, now: int) -> None:
        self._post(("tick", j, now))
        self._sent.append([j, now, None])

    def _send_ahead(self, j: int) -> None:
        period, phase, end = self._schedule
        while self._next_ahead <= j + self.lookahead and self._next_ahead * period + phase < end:
            self._send(self._next_ahead, self._next_ahead * period + phase)
            self._next_ahead += 1

    def request(self, j: int, now: int, misses: dict, late: dict) -> None:
        counts = (dict(misses), dict(late))
        self.pending += 1
        if self._schedule is None:
            self._send(j, now)
            self._sent[-1][2] = counts
            return
        self._send_ahead(j)
        for r in self._sent:
            if r[0] == j:
                if r[1] != now:
                    raise LocalizerError(f"localizer tick {j} was sent ahead for t={r[1]} ns but requested at "
                                         f"t={now} ns: a pacer that can be late must not promise exact deadlines")
                r[2] = counts
                return
        raise LocalizerError(f"localizer tick {j} was never sent ahead (simulated schedule broken)")

    def result(self, block: bool = True) -> LocalizerTick | None:
        """The result of the oldest request, in order; None when not done yet (block=False) or nothing was
        requested."""
        if not self._sent or self._sent[0][2] is None:
            return None
        if not block and not self._conn.poll(0):
            return None
        res: LocalizerTick = self._receive(None, expect="tick")
        _with_loop_counts(res, *self._sent.popleft()[2])
        self.pending -= 1
        if res.hand is not None:
            from robot_bridge.records import HandObservation
            t, p, cov, age, status = res.hand
            res.hand = HandObservation(t, p, cov, age_ns=age, status=status)
        return res

    def _wait(self, timeout_s: float) -> bool:
        import subprocess
        try:
            self._proc.wait(timeout_s)
            return True
        except subprocess.TimeoutExpired:
            return False

    def close(self) -> None:
        """Stop the child (ticks sent ahead and never requested are dropped)."""
        try:
            self._conn.send(None)
        except OSError:
            pass
        deadline = time.monotonic() + 5.0
        while self._proc.poll() is None and time.monotonic() < deadline:
            try:  # drain results still on their way, so the child is never stuck sending
                if self._conn.poll(0.05):
                    self._conn.recv()
            except (EOFError, OSError):
                break
        if not self._wait(1.0):
            self._proc.kill()
            self._wait(1.0)
        self._conn.close()


if __name__ == "__main__":
    import signal
    import sys
    from multiprocessing.connection import Connection
    from hrc_localizer.runtime import localizer_process  # the package's classes, not __main__'s, get pickled
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the loop decides when to stop (it closes the connection)
    localizer_process._child(Connection(int(sys.argv[1])))
