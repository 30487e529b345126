"""Faults of the runtime itself, judged by what the monitor did and by the truth: the localizer process
stalled (SIGSTOP) during a realtime run, and a sensor port disconnected during a live run. A stalled
localizer makes the hand observation age: the monitor must stop the arm once its age passes the budget
that S_p's reaction time allows, and stay stopped until fresh estimates arrive. A disconnect must stop the
arm and replay exactly (the source's word is recorded as an input)."""
from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np

import hrc_localizer.runtime.localizer_process as lp
from hrc_localizer.runtime.replay import replay
from hrc_localizer.runtime.session import RunOptions, run
from robot_bridge.monitor import MonitorParams
from robot_bridge.ssm import SsmParams

STALL_S = 1.0
PERIOD_MS = 1.0


def test_a_stalled_localizer_stops_the_arm_within_the_age_budget(monkeypatch, tmp_path):
    processes, started = [], threading.Event()

    class Watched(lp.LocalizerProcess):
        def start(self, origin_ns: int = 0) -> None:
            processes.append(self)
            super().start(origin_ns)
            started.set()

    def stall():
        started.wait()
        time.sleep(2.5)
        os.kill(processes[0].pid, signal.SIGSTOP)
        try:
            time.sleep(STALL_S)
        finally:
            os.kill(processes[0].pid, signal.SIGCONT)

    monkeypatch.setattr(lp, "LocalizerProcess", Watched)
    monkeypatch.setattr("hrc_localizer.runtime.session.LocalizerProcess", Watched, raising=False)
    threading.Thread(target=stall, daemon=True).start()
    traces: list = []
    summary, _parts = run(RunOptions(scenario="task2", seed=1, method="wls", duration_s=6.0, realtime=True,
                                     out=str(tmp_path / "r.mcap"), plot=False), note=lambda *_: None, trace_out=traces)
    tr = traces[0]
    t = np.asarray(tr.t_ns) / 1e9
    judged = np.asarray(tr.hand_index)              # per monitor tick: the estimate it judged
    change = np.flatnonzero(np.diff(judged)) + 1
    starts = np.concatenate(([0], change))
    lengths = np.diff(np.concatenate((starts, [len(judged)])))
    k = int(np.argmax(lengths))                     # the longest run of ticks on one estimate: the stall
    first, n = starts[k], lengths[k]
    assert n * PERIOD_MS / 1e3 > 0.5 * STALL_S       # the stall is in the trace
    seen_s = tr.est_t_ns[judged[first]] / 1e9        # that estimate's time
    # the policy (robot_bridge.monitor): past the age budget the scale is capped (stale), past the budget plus
    # the reaction time S_p assumes the hand is gone and the arm stops; the age is at least the time since
    # the estimate (+ a tick of rounding)
    params = MonitorParams()
    budget_s = params.hand_age_budget_ns / 1e9
    limit_s = budget_s + SsmParams().t_react_s
    window = np.arange(first, first + n)
    stale = window[t[window] > seen_s + budget_s + 0.002]
    gone = window[t[window] > seen_s + limit_s + 0.002]
    scale = np.asarray(tr.scale)
    print(f"\nlocalizer stalled: {n} monitor ticks on one estimate ({n * PERIOD_MS / 1e3:.2f} s); "
          f"{len(stale)} past the age budget (max scale {scale[stale].max():.3f}), {len(gone)} past the hard limit "
          f"(max scale {scale[gone].max():.3f}), reasons {sorted({tr.reason[i] for i in gone})}")
    assert len(gone) > 200 and scale[gone].max() == 0.0
    assert scale[stale].max() <= params.stale_scale_cap
    assert summary["violations"] == 0


def test_a_port_disconnect_stops_the_arm_and_replays_exactly(tmp_path):
    from tests.runtime import test_live_run as live
    from tests.runtime.conftest import run_cli
    cell, anchors, cell_file, (tag_m, tag_s), (base_m, base_s) = live.live_cell(tmp_path)
    stop, unplugged = threading.Event(), threading.Event()

    def feed_then_unplug():
        """The base keeps sending; the tag sends for 2 s, then its USB adapter is pulled (the pseudo-terminal's
        master side closes: the reader's next read fails as on a vanished device)."""
        tag_stop = threading.Event()
        t = threading.Thread(target=live._feed, args=(tag_m, base_m, anchors, cell.barometer.base_height_m, tag_stop),
                             daemon=True)
        t.start()
        time.sleep(2.0)
        tag_stop.set()
        t.join(2.0)
        os.close(tag_m)
        unplugged.set()
        live._feed(None, base_m, anchors, cell.barometer.base_height_m, stop)

    feeder = threading.Thread(target=feed_then_unplug, daemon=True)
    feeder.start()
    rec, summ = tmp_path / "live.mcap", tmp_path / "live.json"
    try:
        assert run_cli("run", "--live", "--cell", cell_file, "--method", "wls", "--duration", 4.0, "--out", rec,
                       "--summary", summ, "--no-plot") == 0
    finally:
        stop.set()
        feeder.join(3.0)
        for fd in (tag_s, base_m, base_s) if unplugged.is_set() else (tag_m, tag_s, base_m, base_s):
            os.close(fd)
    from hrc_localizer.runtime.recording import read_messages
    _info, msgs = read_messages(rec)
    words = [m[3] for m in msgs if m[0] == "/sensors/source_status"]
    scale = [(m[3]["t_ns"], m[3]["scale"], m[3]["reason"]) for m in msgs if m[0] == "/safety/scale"]
    print(f"\nsource words: {[(w['sensor'], w['state']) for w in words]}")
    assert ("tag", "disconnected") in [(w["sensor"], w["state"]) for w in words]
    assert scale[-1][1] == 0.0 and scale[-1][2] in ("hand_lost", "hand_stale")
    res = replay(rec)   # the disconnect is an input of the recording: replay reproduces every output
    assert res.ok and res.compared["/runtime/status"] > 0, res.report()
