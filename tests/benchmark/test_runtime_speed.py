"""`benchmark --suite runtime-speed`: the shape of what it measures and writes (never how fast: performance is
measured by the benchmark itself, not asserted in tests)."""
from __future__ import annotations

import json

import pytest

from hrc_localizer.benchmark import runtime_speed as rs
from hrc_localizer.cli import main


def test_nearfield_scenarios_are_the_campaign_ones():
    names = rs.nearfield_scenarios()
    assert {"handover", "reach-in", "lunge", "occluded-approach", "dropout-near"} <= set(names)
    assert not {"task1", "task2", "arm1"} & set(names)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """Every part of the suite, as short as it goes: 2 headless runs of 1 s, a 1 s recorded run, 2 campaign
    runs on one Dask worker."""
    pytest.importorskip("distributed")
    out = tmp_path_factory.mktemp("speed")
    cfg = rs.SpeedConfig(("handover", "lunge"), headless_runs=2, duration_s=1.0, demo_duration_s=1.0,
                         campaign_runs=2, workers=1)
    res = rs.run_runtime_speed(cfg, out)
    return res, rs.write_outputs(out, res, "test"), out


def test_headless_part_times_every_run_and_pools_the_ticks(small):
    res, _paths, _out = small
    h = res.headless
    assert [(r["scenario"], r["seed"]) for r in h["runs"]] == [("handover", 1), ("lunge", 1)]
    for r in h["runs"]:
        assert r["sim_s"] == pytest.approx(1.0)
        assert r["cpu_s"] == pytest.approx(r["simulate_cpu_s"] + r["run_cpu_s"])
        assert r["x_realtime_cpu"] == pytest.approx(r["sim_s"] / r["cpu_s"])
    x = h["x_realtime_cpu"]
    assert x["p10"] <= x["p50"] <= x["p90"]
    for ticks in (h["monitor_tick_us"], h["localizer_tick_us"]):
        assert 0 < ticks["p50"] <= ticks["p99"] <= ticks["max"]
    assert 0 < h["monitor_loop_fraction"] + h["localizer_loop_fraction"] <= 1.0
    assert h["start_up"]["sim_s"] == rs.WARM_UP_S


def test_recorded_part_runs_the_cli_in_a_subprocess(small):
    res, _paths, out = small
    r = res.recorded
    assert r["command"].startswith("hrc-localizer run --scenario task2 --duration 1")
    assert (out / "task2.mcap").is_file() and (out / "task2.json").is_file()
    assert r["x_realtime_wall"] == pytest.approx(r["sim_s"] / r["wall_s"])
    assert r["tick_p99_us"] > 0 and r["cpu_s_all_processes"] > 0


def test_campaign_part_projects_a_thousand_runs(small):
    res, _paths, _out = small
    c = res.campaign
    assert c["runs"] == 2 and c["workers"] == 1
    assert c["runs_per_min"] == pytest.approx(120.0 / c["wall_s"])
    assert c["projected_1000_cpu_s"] >= rs.CAMPAIGN_TARGET_RUNS * c["run_cpu_s"]["p50"]
    assert c["x_realtime_per_core_cpu"] == pytest.approx(1.0 / c["run_cpu_s"]["p50"])


def test_outputs_hold_every_number_and_judge_only_the_target_runs(small):
    res, paths, _out = small
    data = json.loads(paths["results"].read_text())
    assert data["suite"] == "runtime-speed" and data["config"]["workers"] == 1
    assert {"headless", "recorded", "campaign", "load_before", "load_after"} <= set(data)
    table = paths["table"].read_text()
    assert "headless x real time (CPU" in table and "projected 1000 runs" in table
    # the headless target holds for any length; the demo and campaign targets only for their own runs
    demo_row = next(line for line in table.splitlines() if line.startswith("| recorded run end to end"))
    assert demo_row.endswith("| N/A |")
    campaign_row = next(line for line in table.splitlines() if "projected 1000 runs" in line)
    assert "N/A (CPU)" in campaign_row
    assert "load average" in table


def test_parts_can_be_skipped(tmp_path):
    cfg = rs.SpeedConfig(("handover",), headless_runs=1, duration_s=0.5, demo_duration_s=0, campaign_runs=0)
    res = rs.run_runtime_speed(cfg, tmp_path)
    assert res.headless is not None and res.recorded is None and res.campaign is None
    assert not any(line.startswith("| recorded") or line.startswith("| campaign") for line in rs.table_lines(res))


def test_cli_refuses_bad_sizes(tmp_path, capsys):
    assert main(["benchmark", "--suite", "runtime-speed", "--runs", "-1", "--out", str(tmp_path)]) == 2
    assert "--runs" in capsys.readouterr().err
    assert main(["benchmark", "--suite", "runtime-speed", "--duration", "0", "--out", str(tmp_path)]) == 2


def test_component_shares_give_a_builtin_to_its_callers():
    monitor = ("/x/robot_bridge/monitor.py", 1, "tick")
    player = ("/x/robot_bridge/trajectory.py", 2, "step")
    wrapper = ("/x/numpy/_methods.py", 3, "_all")
    builtin = ("~", 0, "<method 'reduce'>")
    loop = ("/x/hrc_localizer/runtime/loop.py", 4, "run")
    stats = {  # func: (cc, nc, tottime, cumtime, {caller: (cc, nc, tottime spent for that caller, cumtime)})
        loop: (1, 1, 0.5, 10.0, {}),
        monitor: (1, 1, 2.0, 5.0, {loop: (1, 1, 2.0, 5.0)}),
        player: (1, 1, 1.0, 2.0, {loop: (1, 1, 1.0, 2.0)}),
        wrapper: (3, 3, 0.3, 1.2, {monitor: (2, 2, 0.2, 0.8), player: (1, 1, 0.1, 0.4)}),
        builtin: (4, 4, 1.2, 1.2, {wrapper: (3, 3, 0.9, 0.9), player: (1, 1, 0.3, 0.3)}),
    }
    shares = rs.component_shares(stats)
    assert sum(shares.values()) == pytest.approx(5.0)
    # the builtin's 1.2 s: 0.9 s through the wrapper (2/3 monitor, 1/3 player) and 0.3 s for the player
    assert shares["monitor: SSM and decision"] == pytest.approx(2.0 + 0.2 + 0.6)
    assert shares["robot program (trajectory player)"] == pytest.approx(1.0 + 0.1 + 0.3 + 0.3)
    assert shares[rs.OTHER] == pytest.approx(0.5)
