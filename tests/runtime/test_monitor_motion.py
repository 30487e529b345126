"""The runtime tells the monitor what the robot program can do next (the player's outlook), so the speed S_p
assumes bounds the arm's approach for the reaction time after every tick (docs/robot_bridge.md, "S_p and
the player agree", there proven for the monitor and player alone; here checked in the cell loop).

Measured from the monitor's own inputs and outputs at every 1 kHz tick t: g(t), the approach row of the
pair it judged at t (recomputed with a separate `SeparationQuery` from the joint state and hand position the
monitor saw: the closest pair, or the capsule at the distance the monitor reported when Z_d along the
normal judged another), and the speed S_p assumed at t. The arm's approach along that direction at every later tick
t' within T_r + latency, g(t) . dq(t'), must not exceed it. With the bare nominal velocity (what runs before
run-spec version 3 passed) it does, on about a fifth of the ticks: the check can fail.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hrc_localizer.runtime.headless import run_headless
from hrc_localizer.runtime.inputs import RunOptions, inputs_for
from robot_bridge import monitor as monitor_module
from robot_bridge.separation import SeparationQuery

DURATION_S = 8.0  # the handover's approach starts at 4.2-5.0 s and the arm resumes, slows and stops in it


def _excess_over_assumed(motion: str, monkeypatch) -> tuple[np.ndarray, int]:
    """Per tick: max over t' in [t, t + T_r + latency] of g(t) . dq(t') minus the assumed approach speed at t
    (m/s); and the number of ticks the arm moved."""
    seen = []
    tick = monitor_module.SafetyMonitor.tick

    def recording_tick(self, t_ns, hand, js, motion_arg=None):
        decision, sep = tick(self, t_ns, hand, js, motion_arg)
        if hand is not None and js is not None:  # (no hand yet at the start: scale 0, nothing assumed)
            seen.append((self, hand.p_m.copy(), js.q_rad.copy(), js.dq_radps.copy(), sep.assumed_approach_speed_mps,
                         sep.distance_m))
        return decision, sep

    monkeypatch.setattr(monitor_module.SafetyMonitor, "tick", recording_tick)
    inputs = inputs_for(RunOptions(scenario="handover", seed=1, duration_s=DURATION_S, plot=False))
    spec = dataclasses.replace(inputs.spec, runtime=dataclasses.replace(inputs.spec.runtime, monitor_motion=motion))
    run_headless(dataclasses.replace(inputs, spec=spec))
    monitor = seen[0][0]
    query = SeparationQuery(monitor.panda, monitor.params.hand_radius_m)
    window = int(round((monitor.ssm.t_react_s + monitor.ssm.sensing_latency_s) / 1e-3))
    dq = np.array([s[3] for s in seen])
    excess = []
    for i, (_, hand_p, q, _, assumed, distance) in enumerate(seen):
        if np.isfinite(assumed):
            pair = query.compute(q, hand_p)
            if pair.distance_m != distance:  # another capsule judged: the one at the reported distance
                objects, d, _ = query.candidates(np.inf)
                pair = query.pair_of(objects[int(np.flatnonzero(d == distance)[0])])
            row = pair.approach_row
            excess.append(float((dq[i:i + window + 1] @ row).max()) - assumed)
    return np.array(excess), int((np.abs(dq).max(axis=1) > 0.0).sum())


def test_the_arm_never_approaches_faster_than_s_p_assumed_within_the_reaction_time(monkeypatch):
    excess, moving = _excess_over_assumed("outlook", monkeypatch)
    assert moving > 1000 and len(excess) > 7000  # the arm works, and the monitor judged it throughout
    assert excess.max() <= 1e-9, f"approach {excess.max():.4f} m/s above the assumed speed"


@pytest.mark.parametrize("motion", ["nominal"])
def test_with_only_the_nominal_velocity_it_does(motion, monkeypatch):
    excess, _ = _excess_over_assumed(motion, monkeypatch)
    assert (excess > 1e-3).mean() > 0.05 and excess.max() > 0.02


def test_run_monitor_parts_near_is_recorded_in_the_spec_and_replays(tmp_path):
    """`run --monitor-parts near`: the run spec records it, so replay rebuilds the same monitor."""
    from hrc_localizer.cli import main
    from hrc_localizer.runtime.recording import RecordingInfo, iter_recording
    from hrc_localizer.runtime.replay import replay
    from hrc_localizer.runtime.spec import RunSpec
    out = tmp_path / "near.mcap"
    assert main(["run", "--scenario", "lunge", "--duration", "2", "--monitor-parts", "near", "--no-plot",
                 "--out", str(out)]) == 0
    info = RecordingInfo()
    for _ in iter_recording(out, info):
        pass
    assert RunSpec.from_metadata(info.metadata).monitor.parts == "near"
    assert replay(out).ok
