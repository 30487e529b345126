"""`run --robot franka`: the real-robot path end to end against a fake pylibfranka that follows the documented
API (tests/robot_bridge/fake_pylibfranka.py), its packets paced in real time as the robot's 1 kHz cycle is:
the robot paces the loop, states are stamped on the loop's time, the commands reach the robot, a lead-in
takes the arm from where it stands to the program, and a communication error mid-run stops the run with a
clear message and a complete recording."""
from __future__ import annotations

import json
import sys
import time

import numpy as np
import pytest

from hrc_localizer.cli import EXIT_ROBOT_FAULT, main
from hrc_localizer.runtime.replay import replay
from tests.robot_bridge import fake_pylibfranka as fake

IP = "172.16.0.2"


@pytest.fixture
def panda(monkeypatch):
    """The fake Panda on the fake network, its readOnce waiting for the next millisecond as the robot does."""
    arm = fake.FakePanda()
    monkeypatch.setitem(fake.NETWORK, IP, arm)
    monkeypatch.setitem(sys.modules, "pylibfranka", fake)
    read = fake.ActiveControlBase.readOnce
    last = [None]

    def paced(self):
        """The robot's packets come a millisecond apart from the first one on."""
        if last[0] is not None:
            due = last[0] + 1e-3
            while time.perf_counter() < due:
                pass
            last[0] = due
        else:
            last[0] = time.perf_counter()
        return read(self)

    monkeypatch.setattr(fake.ActiveControlBase, "readOnce", paced)
    return arm


def _run(tmp_path, *extra):
    rec, summ = tmp_path / "r.mcap", tmp_path / "s.json"
    # uncalibrated: the port's pacing needs an arm that moves, and wls's calibrated Z_d (~2.8 m) keeps it
    # stopped with the task2 worker 1.3 m away (docs/benchmark.md, near-field)
    code = main(["run", "--scenario", "task2", "--robot", "franka", "--robot-ip", IP, "--method", "wls",
                 "--uncertainty", "none", "--duration", "5", "--out", str(rec), "--summary", str(summ), "--no-plot",
                 *extra])
    return code, rec, summ


def test_a_run_on_the_robot_is_paced_by_it_and_its_states_are_fresh(panda, tmp_path):
    code, rec, summ = _run(tmp_path)
    assert code == 0
    s = json.loads(summ.read_text())
    assert "robot_state_stale" not in s["scale_reasons"] and "robot_state_invalid" not in s["scale_reasons"]
    assert s["moving_fraction"] > 0.1 and s["clear_fraction"] > 0.1  # the arm worked through the robot
    assert len(panda.commands) >= 4900 and all(kind == "position" for kind, _ in panda.commands)
    assert panda.stop_calls == 1                                      # the motion was ended at the close
    res = replay(rec)
    assert res.ok, res.report()


def test_a_lead_in_takes_the_arm_from_where_it_stands(panda, tmp_path):
    start = np.asarray(fake.READY) + np.array([0.3, 0.1, 0.0, -0.1, 0.0, 0.1, 0.0])
    panda.q_d = start.copy()
    code, rec, summ = _run(tmp_path)
    assert code == 0
    commanded = np.array([q for _kind, q in panda.commands])
    assert np.max(np.abs(commanded[0] - start)) < 1e-6          # no jump at the first packet
    reached = np.max(np.abs(commanded - np.asarray(fake.READY)), axis=1) < 1e-3
    assert reached.any()                                        # the lead-in reached the program's first pose
    assert json.loads(summ.read_text())["robot_faults"] == 0


def test_a_communication_error_mid_run_stops_it_with_the_reason_and_keeps_the_recording(panda, tmp_path, capsys):
    panda.inject(1500, "network")
    code, rec, summ = _run(tmp_path)
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == EXIT_ROBOT_FAULT
    assert "robot fault: communication with the Panda failed" in err and "UDP receive: Timeout" in err
    assert not summ.exists()
    res = replay(rec)   # complete up to the fault: every recorded tick replays
    assert res.ok and res.ticks["monitor"] >= 1400, res.report()


def _cell_with_limit_fraction(tmp_path, fraction: float):
    import dataclasses
    import scenarios
    from hrc_localizer.cell import load_cell
    cell = load_cell(scenarios.default_cell_path())
    path = tmp_path / f"cell-{fraction}.toml"
    path.write_text(dataclasses.replace(cell, robot=dataclasses.replace(cell.robot, limit_fraction=fraction)).to_toml())
    return path


def test_the_robot_is_planned_within_a_margin_below_the_limits_libfranka_enforces(panda, tmp_path):
    """Stops from motion (the tag silent twice) stay within libfranka's rate limits by default (90 % of the
    Panda's limits, docs/robot_bridge.md); planned at the full limits, the same stops ride on them and
    libfranka's limiter would change the stop the monitor assumed."""
    outages = ["--fault", "tag:1.5-2.0", "--fault", "tag:3.0-3.5"]
    code, _rec, summ = _run(tmp_path, *outages)
    s = json.loads(summ.read_text())
    assert code == 0 and s["stops"] >= 1 and s["moving_fraction"] > 0.1, s["stops_by_reason"]
    assert panda.beyond_rate_limits == []
    assert s["robot_limit_fraction"] == pytest.approx(0.9)

    full = fake.FakePanda()
    fake.NETWORK[IP] = full
    code, _rec, summ = _run(tmp_path, "--cell", str(_cell_with_limit_fraction(tmp_path, 1.0)), *outages)
    assert code == 0 and json.loads(summ.read_text())["stops"] >= 1
    assert {what for _cycle, what in full.beyond_rate_limits} & {"acceleration", "jerk"}
