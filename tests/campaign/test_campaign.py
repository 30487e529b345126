"""Campaigns: per-run results on a Dask LocalCluster of two worker processes are identical to the same runs
made one by one; an interrupted campaign resumes; the bounds are the exact binomial ones."""
from __future__ import annotations

import json

import pytest

from hrc_localizer.campaign.plan import plan, run_seed
from hrc_localizer.campaign.results import ResultStore
from hrc_localizer.campaign.stats import clopper_pearson_upper
from hrc_localizer.campaign.worker import TIMING_KEYS

ESTIMATOR = "robust-ekf+snapshot+geo-lstm"  # the recommended estimator's name in the calibration file

pytest.importorskip("distributed")


def _deterministic(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING_KEYS}


@pytest.fixture(scope="module")
def tasks():
    return plan(["task2", "task1"], runs=2, campaign_seed=7, methods=["wls"], duration_s=2.0)


def test_every_method_meets_the_same_world_and_seeds_differ_per_run():
    t = plan(["task2"], runs=2, campaign_seed=7, methods=["recommended", "wls"])
    assert [x.run_seed for x in t] == [t[0].run_seed] * 2 + [t[2].run_seed] * 2 and t[0].run_seed != t[2].run_seed
    assert run_seed(7, "task2", 0) == run_seed(7, "task2", 0) != run_seed(8, "task2", 0)


def test_a_campaign_on_two_dask_workers_equals_the_runs_one_by_one(tasks, tmp_path):
    from hrc_localizer.campaign.execute import run_tasks
    from hrc_localizer.campaign.worker import execute
    store = ResultStore(tmp_path)
    stats = run_tasks(tasks, store, workers=2)
    assert stats["ran"] == len(tasks) and stats["failed"] == 0
    on_dask = {r["run_id"]: _deterministic(r) for r in store.finished()}
    one_by_one = {t.run_id: _deterministic(execute(t)) for t in tasks}
    assert on_dask == one_by_one
    # resuming runs nothing again
    assert run_tasks(tasks, store, workers=2)["ran"] == 0


def test_a_line_cut_by_an_interruption_is_dropped_and_the_rest_kept(tmp_path):
    store = ResultStore(tmp_path)
    store.append({"run_id": "a", "x": 1})
    with store.path.open("a") as f:
        f.write('{"run_id": "b", "x"')  # the process died here
    store = ResultStore(tmp_path)
    store.append({"run_id": "c", "x": 3})
    assert [r["run_id"] for r in store.finished()] == ["a", "c"]
    assert all(json.loads(line) for line in store.path.read_text().splitlines())


def test_clopper_pearson_upper_bounds():
    assert clopper_pearson_upper(0, 10_000) == pytest.approx(1 - 0.05 ** (1 / 10_000), rel=1e-9)
    assert clopper_pearson_upper(0, 10_000) < 3e-4
    assert clopper_pearson_upper(3, 10) == pytest.approx(0.6066, abs=1e-3)   # tables: 0.6065
    assert clopper_pearson_upper(10, 10) == 1.0


def test_report_only_reports_the_finished_runs_and_leaves_a_running_campaign_alone(tasks, tmp_path, capsys):
    from hrc_localizer.campaign.worker import execute
    from hrc_localizer.cli import main
    store = ResultStore(tmp_path)
    store.append(execute(tasks[0]))
    with store.path.open("a") as f:
        f.write('{"run_id": "task1/wls/000000", "vio')  # another process is writing this line now
    before = store.path.read_bytes()
    rc = main(["campaign", "--scenarios", "task2,task1", "--runs", "2", "--seed", "7", "--method", "wls",
               "--duration", "2", "--out", str(tmp_path), "--report-only"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == {
        "runs": 1, "planned": len(tasks), "report": str(tmp_path / "report.md")}
    assert store.path.read_bytes() == before  # the line being written is not cut
    report = (tmp_path / "report.md").read_text()
    assert f"1 of the {len(tasks)} planned" in report and "task2" in report
    assert not (tmp_path / "worst").exists()
    assert main(["campaign", "--scenarios", "task2", "--runs", "1", "--out", str(tmp_path / "none"),
                 "--report-only"]) == 2


def test_the_task_time_ratio_says_how_many_runs_it_is_over():
    from hrc_localizer.campaign.report import _ratio, group_stats
    rows = [{"task_time_ratio": 2.0}, {"task_time_ratio": 3.0}, {"task_time_ratio": None}]
    assert _ratio(group_stats(rows)) == "2.50 (2 of 3 runs)"
    assert _ratio(group_stats([{"task_time_ratio": None}] * 4)) == "no cycle in 4 runs"


def test_the_report_pools_each_method_over_its_scenarios():
    from hrc_localizer.campaign.report import pooled_groups
    rows = ([{"scenario": "a", "requested": "wls", "violations": 0}] * 3
            + [{"scenario": "b", "requested": "wls", "violations": 1}]
            + [{"scenario": "a", "requested": "recommended", "violations": 0}] * 2)
    pooled = pooled_groups(rows)
    assert list(pooled) == [("**all 2 scenarios**", "wls")]  # recommended ran in one scenario: nothing to pool
    g = pooled[("**all 2 scenarios**", "wls")]
    assert (g["runs"], g["runs_with_violation"]) == (4, 1)
    assert g["violation_upper_95"] == pytest.approx(clopper_pearson_upper(1, 4), rel=1e-12)


def test_ctrl_c_stops_a_campaign_with_its_finished_runs_kept_and_the_same_command_resumes(tmp_path):
    """SIGINT to the process group (what a terminal's Ctrl-C sends): the campaign stops, exit 130, says
    how many runs are stored; every stored line parses; the same command then runs only the rest."""
    import os
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "c"
    cmd = [sys.executable, "-c", "import sys; from hrc_localizer.cli import main; sys.exit(main())", "campaign", "--scenarios", "task1", "--runs", "40",
           "--method", "wls", "--duration", "1", "--workers", "2", "--worst", "0", "--out", str(out)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            start_new_session=True)  # its own group, SIGINT at its default (a shell's & ignores it)
    store = out / "runs.jsonl"
    deadline = time.monotonic() + 300
    while not (store.exists() and store.read_text().count("\n") >= 2):  # waiting, not a timing assertion
        assert proc.poll() is None and time.monotonic() < deadline, "the campaign ended before two runs"
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    kept = [json.loads(line) for line in store.read_text().splitlines()]
    assert 2 <= len(kept) < 40 and f"campaign interrupted: {len(kept)} of 40 planned runs" in err
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resumed past {len(kept)}" in resumed.stderr
    assert sorted(r["index"] for r in ResultStore(out).finished()) == list(range(40))


def test_verify_re_makes_stored_runs_and_names_a_changed_field(tasks, tmp_path, capsys):
    """`campaign --verify`: stored runs re-made with this build are identical; a stored field that no
    longer matches (as after a code change) is named and the command exits 1."""
    from hrc_localizer.campaign.verify import pick, verify
    from hrc_localizer.campaign.worker import execute
    from hrc_localizer.cli import main
    store = ResultStore(tmp_path)
    rows = [execute(t) for t in tasks]
    for r in rows:
        store.append(r)
    assert all(r["identical"] for r in verify(store.finished(), tasks, len(tasks)))
    # half by margin, half by injected faults, no run twice
    chosen = [r["run_id"] for r in pick(store.finished(), 3)]
    assert len(set(chosen)) == 3
    changed = dict(rows[1], estimate_rmse_m=rows[1]["estimate_rmse_m"] + 1e-12)
    store.append(changed)  # the last stored row of a run is the one that counts
    argv = ["campaign", "--scenarios", "task2,task1", "--runs", "2", "--seed", "7", "--method", "wls",
            "--duration", "2", "--out", str(tmp_path), "--verify", str(len(tasks))]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"{changed['run_id']}" in err and "DIFFERENT in estimate_rmse_m" in err
    report = json.loads((tmp_path / "verify.json").read_text())
    assert report["verified"] == len(tasks) and report["identical"] == len(tasks) - 1


def test_a_campaign_can_hold_every_near_part_to_its_s_p_and_its_rows_say_so():
    """`--monitor-parts near` reaches every run's monitor (the run spec of its recording) and each row names
    it; rows of the default keep the keys they always had (stored campaigns still verify)."""
    from hrc_localizer.campaign.worker import execute
    near = plan(["lunge"], 1, 3, ["recommended"], 1.0, "near")[0]
    default = plan(["lunge"], 1, 3, ["recommended"], 1.0)[0]
    assert execute(near)["monitor_parts"] == "near" and "monitor_parts" not in execute(default)


def test_a_campaign_can_size_z_d_along_the_normal_and_its_rows_say_so(monkeypatch):
    """`--z-d-along normal` reaches every run's monitor (its run spec) and each row names it; rows of the
    default keep the keys they always had."""
    from hrc_localizer.campaign.worker import execute
    from hrc_localizer.runtime import headless
    from hrc_localizer.uncertainty import load_calibration
    seen = []
    run_headless = headless.run_headless
    along = plan(["lunge"], 1, 3, ["recommended"], 1.0, z_d_along="normal")[0]
    default = plan(["lunge"], 1, 3, ["recommended"], 1.0)[0]
    monkeypatch.setattr(headless, "run_headless", lambda inputs, **kw: seen.append(
        (inputs.spec.monitor.z_d_along, inputs.spec.uncertainty.factor)) or run_headless(inputs, **kw))
    row, plain = execute(along), execute(default)
    shipped = load_calibration()
    assert seen == [("normal", shipped.for_method(ESTIMATOR, "normal").factor),
                    ("largest_axis", shipped.for_method(ESTIMATOR).factor)]  # each with its own calibration
    assert seen[0][1] != seen[1][1]
    assert row["z_d_along"] == "normal" and "z_d_along" not in plain


def test_a_campaign_along_the_normal_without_its_calibration_stops_before_any_run(monkeypatch, tmp_path, capsys):
    """A method calibrated only on the largest axis cannot run along the normal: one error, naming the command
    that fits it, before the cluster starts (not a failed row per run)."""
    import hrc_localizer.uncertainty as unc
    from hrc_localizer.cli import main
    axis_only = unc.parse_calibration('format_version = 1\n[method."wls"]\nfactor = 1.0\nfloor_m = 0.7\n'
                                      'degraded_factor = 1.0\ndegraded_floor_m = 0.4\n', "axis-only.toml")
    monkeypatch.setattr(unc, "load_calibration", lambda *a: axis_only)
    rc = main(["campaign", "--scenarios", "lunge", "--runs", "1", "--method", "wls", "--z-d-along", "normal",
               "--out", str(tmp_path / "c")])
    assert rc == 2
    assert "no calibration along the normal for 'wls'" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_recommended_and_wls_are_compared_on_the_productivity_of_every_run():
    """Few 20 s runs complete a cycle; the mean speed scale says how much work every run did."""
    from hrc_localizer.campaign.report import _side_by_side, group_stats
    rec = [{"mean_scale": 0.5, "task_time_ratio": None, "stopped_fraction": 0.4, "violations": 0},
           {"mean_scale": 0.3, "task_time_ratio": 2.0, "stopped_fraction": 0.5, "violations": 0}]
    wls = [{"mean_scale": 0.001, "task_time_ratio": None, "stopped_fraction": 1.0, "violations": 0}] * 2
    table = _side_by_side({("lunge", "recommended"): group_stats(rec), ("lunge", "wls"): group_stats(wls)})
    row = next(line for line in table.splitlines() if line.startswith("| lunge |"))
    assert row.split(" | ")[1:3] == ["2.00 (1 of 2 runs) / no cycle in 2 runs", "0.400 / 0.001"]


def test_runs_without_a_cycle_bound_the_ratio_from_below():
    from hrc_localizer.campaign.report import _ratio, group_stats
    rows = [{"task_time_ratio": 2.0}, {"task_time_ratio": None, "task_time_ratio_lower_bound": 4.0},
            {"task_time_ratio": None, "task_time_ratio_lower_bound": 5.0}]
    assert _ratio(group_stats(rows)) == "2.00 (1 of 3 runs); the others >= 4.50"
    assert _ratio(group_stats(rows[1:])) == "no cycle in 2 runs; those >= 4.50"


def test_a_stored_row_is_judged_on_the_fields_it_has(monkeypatch):
    """A field added to the rows after a run was stored is listed, not a difference; a stored field the
    re-made run lacks, or that changed, is one."""
    from hrc_localizer.campaign import verify as V
    task = plan(["lunge"], 1, 3, ["wls"], 1.0)[0]
    made = {"run_id": task.run_id, "violations": 0, "min_margin_m": 0.4, "new_key": 1.0, "wall_s": 9.0}
    monkeypatch.setattr(V, "execute", lambda t: dict(made))
    stored = {"run_id": task.run_id, "violations": 0, "min_margin_m": 0.4, "wall_s": 1.0}
    (res,) = V.verify([stored], [task], 1)
    assert res["identical"] and res["new_fields"] == ["new_key"] and res["differences"] == {}
    (res,) = V.verify([dict(stored, contacts=0)], [task], 1)
    assert not res["identical"] and res["differences"] == {"contacts": [0, None]}
