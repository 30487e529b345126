"""The deterministic fixed-rate cell loop: one 1 kHz thread on absolute deadlines, the same code in
simulated and realtime mode (only the injected clock and pacer differ), the 20 Hz localizer beside it
(`localizer_process`: in a child process, or inline).

Schedule (loop time t = 0 at the start; P = monitor period, 1 ms; L = localizer period, 50 ms):

    for each 1 kHz deadline k * P:
        pacer.wait_until(k * P); now = clock.now_ns()
        if now - k * P >= P: the deadline(s) passed -> skip to the latest one, count the skipped ticks
        localizer results requested earlier: take them (simulated mode waits for the one due; realtime
            takes what is done) -> record their messages, the monitor's hand observation is updated
        monitor tick at t = k * P (the robot's cycle grid): robot.read_state -> MonitorStage.tick -> command
        if a localizer deadline j * L + phase <= k * P is due: request localizer tick j at t = now
            (skipped ones counted): devices.poll(now) -> raw -> parse -> front end -> estimator
        display slot (k % (scene period / P) == scene slot): foxglove scene + transforms
        flush slot: Recorder.tick(now) (flush at least once a second of loop time, rotate)

The localizer tick requested in slot j reaches the monitor at the next millisecond (the monitor runs
first in a shared slot, so the 1 kHz tick is never delayed by the 20 Hz work), and in realtime mode
later if it is not done by then. Missed deadlines are skipped, never burst; their counts go to
`/runtime/status` and the summary. In simulated mode the pacer moves a ManualClock, so every tick lands
exactly on its deadline and nothing is ever missed.

`LoopTrace` keeps what the summary needs (per monitor tick: time, scale, reason, joint state; truth; tick
durations) in memory.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from hrc_localizer.runtime import topics as T


@dataclass
class LoopTrace:
    """Per-run record for the summary. Durations are wall nanoseconds (time.perf_counter_ns)."""

    t_ns: list[int] = field(default_factory=list)
    scale: list[float] = field(default_factory=list)
    reason: list[str] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    dq: list[np.ndarray] = field(default_factory=list)
    ddq: list[np.ndarray] = field(default_factory=list)
    est_t_ns: list[int] = field(default_factory=list)
    est_p: list[np.ndarray] = field(default_factory=list)
    est_cov: list[np.ndarray] = field(default_factory=list)
    est_status: list[str] = field(default_factory=list)
    truth_t_ns: list[int] = field(default_factory=list)
    truth_p: list[tuple] = field(default_factory=list)
    sensor_states: list[dict] = field(default_factory=list)  # per localizer tick: stream -> watchdog state
    sep_d: list[float] = field(default_factory=list)
    sep_sp: list[float] = field(default_factory=list)
    sep_zd: list[float] = field(default_factory=list)      # per monitor tick: Z_d the monitor used (m)
    sep_normal: list[np.ndarray] = field(default_factory=list)  # per monitor tick: the judged pair's normal
    zd_along: str = "largest_axis"  # what the Z_d of `sep_zd` bounds (`MonitorParams.z_d_along`)
    hand_index: list[int] = field(default_factory=list)    # per monitor tick: the estimate it judged (-1: none)
    stop: list = field(default_factory=list)  # per monitor tick: the monitor's StopSim from the state (None: none)
    localizer_tick_ns: list[int] = field(default_factory=list)
    monitor_tick_ns: list[int] = field(default_factory=list)
    scene_ns: list[int] = field(default_factory=list)
    lateness_ns: list[int] = field(default_factory=list)
    misses: dict[str, int] = field(default_factory=lambda: {"monitor": 0, "localizer": 0})
    wall_s: float = 0.0
    loop_ns: int = 0


@dataclass
class LocalizerView:
    """What the loop knows of the localizer: the latest hand observation and estimate (None before the
    first result)."""

    hand: object = None
    estimate: object = None


class CellLoop:
    """Wires the localizer (devices -> LocalizerStage) -> MonitorStage -> robot port, everything through
    `recorder`.

    clock: the loop clock (ManualClock in simulated mode, LoopClock(MonotonicClock) live); pacer: its pacer;
    localizer: `InlineLocalizer` / `LocalizerProcess` (`localizer_process`); robot: a robot port; scene:
    optional `SceneBuilder`; duration_ns: loop time to run."""

    def __init__(self, *, clock, pacer, localizer, monitor, robot, recorder, params, duration_ns: int,
                 scene=None, trace: LoopTrace | None = None, on_progress=None) -> None:
        self.clock, self.pacer = clock, pacer
        self.localizer, self.monitor, self.robot = localizer, monitor, robot
        self.view = LocalizerView()
        self.recorder, self.p, self.scene = recorder, params, scene
        self.duration_ns = int(duration_ns)
        self.trace = trace or LoopTrace()
        self.on_progress = on_progress
        self._stop = False
        # per requested localizer tick: host time minus tick time at the request (0 unless robot-paced)
        self._host_minus_tick: dict[int, int] = {}

    def stop(self) -> None:
        """Ask the loop to end after the current tick (signal handlers, live runs)."""
        self._stop = True

    def run(self) -> LoopTrace:
        from robot_bridge.records import JointCommand

        p, tr, rec = self.p, self.trace, self.recorder
        tr.zd_along = self.monitor.monitor.params.z_d_along
        P, L = p.monitor_period_ns, p.localizer_period_ns
        loc_every = L // P
        phase = p.localizer_phase_ns
        scene_every = p.scene_period_ns // P if (self.scene is not None and p.scene_period_ns) else 0
        scene_slot = (p.scene_slot_ns // P) % scene_every if scene_every else 0
        flush_slot = (scene_slot + 1) % loc_every
        n_ticks = self.duration_ns // P
        clock, pacer, robot = self.clock, self.pacer, self.robot
        loc, mon, view = self.localizer, self.monitor, self.view
        wait_for_localizer = not pacer.realtime  # simulated: the result is due at the next tick, exactly
        # a real robot's cycle paces the loop: ticks are on the robot's time, the localizer on this host's
        robot_paced = pacer.paced_by_robot
        perf = time.perf_counter_ns
        misses, late_count = tr.misses, {"monitor": 0}
        next_loc = 0  # index of the next localizer deadline (in localizer periods)
        wall0 = perf()
        k = 0
        progress_every = max(1, 10_000_000_000 // P)
        while k < n_ticks and not self._stop:
            deadline = k * P
            pacer.wait_until(deadline)
            now = clock.now_ns()
            if robot_paced and pacer.missed:  # the robot's grid is the deadline grid: it says what was missed
                misses["monitor"] += pacer.missed
                k += pacer.missed
                if k >= n_ticks:
                    break
                deadline = k * P
            lateness = now - deadline
            if lateness >= P and not robot_paced:  # missed: skip to the latest passed deadline, never burst
                skip = lateness // P
                misses["monitor"] += skip
                k += skip
                if k >= n_ticks:
                    break
                deadline = k * P
                lateness = now - deadline
            if pacer.realtime:
                tr.lateness_ns.append(lateness)
                if lateness > P // 2:
                    late_count["monitor"] += 1

            # --- localizer results: visible to the monitor from this tick on -------------------------------
            while loc.pending:
                res = loc.result(block=wait_for_localizer)
                if res is None:
                    break
                self._take(res)

            # --- 1 kHz safety tick --------------------------------------------------------------------------
            # (at the scheduled time: the robot's cycle is the deadline grid; jitter must not reach the
            # trajectory, whose finite differences the robot checks)
            w0 = perf()
            js = robot.read_state()
            cmd = mon.tick(deadline, js, view.hand)
            if cmd is None:  # scripted arm: the port ignores commands but keeps its cycle
                cmd = JointCommand(deadline, js.q_rad, js.dq_radps, np.zeros(7), "scripted")
            robot.command(cmd)
            w1 = perf()
            tr.monitor_tick_ns.append(w1 - w0)
            dec, sep = mon.decision, mon.separation
            tr.t_ns.append(deadline)
            tr.scale.append(dec.scale)
            tr.reason.append(dec.reason)
            tr.q.append(js.q_rad)
            tr.dq.append(js.dq_radps)
            tr.ddq.append(js.ddq_radps2)
            tr.sep_d.append(sep.distance_m)
            tr.sep_sp.append(sep.protective_distance_m)
            tr.sep_zd.append(sep.z_d_m)
            tr.sep_normal.append(sep.normal)
            tr.hand_index.append(len(tr.est_t_ns) - 1)
            tr.stop.append(mon.stop_sim)

            # --- 20 Hz localisation tick (runs beside the loop; the result is taken at a later tick) --------
            j = (deadline - phase) // L
            if deadline >= phase and j >= next_loc:
                if j > next_loc:  # localizer deadlines that passed inside skipped monitor ticks
                    misses["localizer"] += j - next_loc
                next_loc = j + 1
                loc.request(j, now, misses, late_count)
                if robot_paced:
                    self._host_minus_tick[j] = now - deadline

            # --- display and flush slots (never in the same millisecond as the localizer tick) ------------
            slot = (k - phase // P) % loc_every
            if scene_every and (k - phase // P) % scene_every == scene_slot and view.hand is not None:
                w3 = perf()
                self.scene.publish(now, view, mon, js)
                tr.scene_ns.append(perf() - w3)
            if slot == flush_slot:
                rec.tick(now)
            if self.on_progress is not None and k % progress_every == 0 and k:
                self.on_progress(now, tr)
            k += 1
        while loc.pending:  # the last tick's localizer result belongs to the run (as its messages did)
            self._take(loc.result(block=True))
        tr.wall_s = (perf() - wall0) / 1e9
        tr.loop_ns = min(k, n_ticks) * P
        return tr

    def _take(self, res) -> None:
        """A localizer tick's result: record its messages, trace it, hand it to the monitor. Robot-paced, the
        hand's time moves from this host's clock to the robot's (the ticks' time base) by the offset between
        the two at the request, which /runtime/status records (`host_minus_tick_ns`) for replay."""
        tr, write = self.trace, self.recorder.write
        offset = self._host_minus_tick.pop(res.j, 0) if self.pacer.paced_by_robot else 0
        for topic, log_time, publish_time, data in res.messages:
            if topic == T.STATUS and self.pacer.paced_by_robot:
                data["host_minus_tick_ns"] = offset
            write(topic, log_time, publish_time, data)
        for t_ns, p_m in res.truth:
            tr.truth_t_ns.append(t_ns)
            tr.truth_p.append(p_m)
        tr.localizer_tick_ns.append(res.duration_ns)
        e = res.estimate
        tr.est_t_ns.append(res.t_ns)
        tr.est_p.append(e.p_m)
        tr.est_cov.append(e.cov_m2)
        tr.est_status.append(res.hand.status)
        tr.sensor_states.append(res.sensors)
        hand = res.hand if not offset else dataclasses.replace(res.hand, t_ns=res.hand.t_ns - offset)
        self.view.hand, self.view.estimate = hand, e
