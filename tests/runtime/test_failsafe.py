"""Fail-safe: when the tag falls silent the watchdog reports it stale, the hand is reported lost/stale and the
one speed scale goes to 0 within the reaction budget; the arm comes to rest; it resumes after data return."""
from __future__ import annotations

import numpy as np

from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.recording import read_messages


def test_stale_tag_stops_the_robot(task1_fault_run):
    rec, summary = task1_fault_run
    _info, msgs = read_messages(rec, {T.SCALE, T.JOINT_STATE, T.STATUS})
    scale = [(lt, m) for tp, lt, _pt, m in msgs if tp == T.SCALE]
    js = [(lt, np.abs(np.array(m["dq_radps"])).max()) for tp, lt, _pt, m in msgs if tp == T.JOINT_STATE]
    status = [(lt, m) for tp, lt, _pt, m in msgs if tp == T.STATUS]
    s = 1e9
    # the arm was working before the outage (otherwise the test would prove nothing)
    assert max(v for t, v in js if 3.0 * s <= t < 4.0 * s) > 0.1
    assert max(m["scale"] for t, m in scale if 3.0 * s <= t < 4.0 * s) > 0.5
    # last tag frame before 4 s + the monitor's 150 ms hand-age budget (+ one localizer tick): scale 0
    during = [m for t, m in scale if 4.25 * s <= t < 6.0 * s]
    assert during and all(m["scale"] == 0.0 for m in during)
    assert {m["reason"] for m in during} <= {"hand_stale", "hand_lost"}
    # the watchdog said so (status is an output)
    assert any(m["sensors"]["uwb"]["state"] == "stale" and m["hand_status"] == "lost" for t, m in status
               if 4.3 * s <= t < 6.0 * s)
    # and the arm came to rest (the Ruckig stop takes well under 0.35 s)
    assert max(v for t, v in js if 4.6 * s <= t < 6.0 * s) < 1e-6
    # the data came back: the scale rises again
    assert max(m["scale"] for t, m in scale if 6.3 * s <= t < 7.0 * s) > 0.0
    assert summary["violations"] == 0
