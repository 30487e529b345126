"""The `real-logs` suite on a synthetic datasets directory: discovery, the calibrate-on-one-half /
score-the-other protocol, still phases, refusals and the targets."""
from __future__ import annotations

import numpy as np
import pytest

from firmware_io.records import TruthSample
from hrc_localizer.benchmark import real_logs as rl
from hrc_localizer.cell import load_cell
from hrc_localizer.cli import main
from hrc_localizer.sensor_log import write_sensor_log
from tests.hrc_localizer import synth as S

OFFSETS = {"A": -0.21, "B": 0.17, "C": -0.3, "D": 0.12}
# anchors along a wall east of the tag's circle (x -0.7..1.3 m), and anchors one above another
LINE = {"A": (2.5, -2.0, 1.0), "B": (2.5, 0.0, 1.05), "C": (2.52, 2.0, 1.1)}
POLE = {"A": (2.5, 0.0, 0.5), "B": (2.5, 0.05, 1.5), "C": (2.55, 0.0, 2.5)}


def _truth_with_still_phase(recs, t0_s, t1_s):
    """Drop the truth samples strictly inside (t0, t1) while the tag sits still there, as a motion-capture
    system that records on change does."""
    return [r for r in recs if not (isinstance(r, TruthSample) and t0_s * 1e9 < r.t_ns < t1_s * 1e9)]


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets")
    lab = root / "lab" / "run1"
    lab.mkdir(parents=True)
    # still for the first 6 s, then a circle
    traj = S.Harmonic((0.3, 0.2, 1.0), (1.0, 1.0, 0.0), (20.0, 20.0, 1.0), (np.pi / 2, 0.0, 0.0))
    still = S.static(tuple(traj.position(0.0)))

    class StillThenCircle(S.Trajectory):
        def position(self, t):
            return still.position(t) if t < 6.0 else traj.position(t - 6.0)

        def velocity(self, t):
            return still.velocity(t) if t < 6.0 else traj.velocity(t - 6.0)

        def acceleration(self, t):
            return still.acceleration(t) if t < 6.0 else traj.acceleration(t - 6.0)

    cfg = S.SynthConfig(duration_s=40.0, seed=8, range_sd_m=0.06, offsets_m=OFFSETS, baro_sd_pa=1.0,
                        imu_rate_hz=None, truth_rate_hz=50.0, round_robin=True, range_rate_hz=40.0)
    recs = _truth_with_still_phase(S.generate(S.PAPER_ANCHORS, StillThenCircle(), cfg), 0.0, 6.0)
    write_sensor_log(lab / "log.csv", recs, anchor_ids=tuple(S.PAPER_ANCHORS))
    (lab / "cell.toml").write_text(S.make_cell(S.PAPER_ANCHORS, offset_sd_m=None).to_toml(), encoding="utf-8")
    for name, anchors in (("line", LINE), ("pole", POLE)):
        (root / name).mkdir()
        recs = _truth_with_still_phase(S.generate(anchors, StillThenCircle(), cfg), 0.0, 6.0)
        write_sensor_log(root / name / "log.csv", recs, anchor_ids=tuple(anchors))
        (root / name / "cell.toml").write_text(S.make_cell(anchors, offset_sd_m=None).to_toml(),
                                               encoding="utf-8")
    return root


@pytest.fixture(scope="module")
def result(datasets, tmp_path_factory):
    return rl.run_real_logs(datasets, work_dir=tmp_path_factory.mktemp("work"))


def _lab(result):
    return [r for r in result.recordings if r["name"] == "lab/run1"]


def test_fill_still_gaps_holds_truth_only_through_still_phases():
    t = (np.array([0.0, 5.0, 6.0, 6.5, 20.0]) * 1e9).astype(np.int64)
    p = np.array([[0, 0, 0], [0, 0, 0.005], [1, 0, 0], [1, 0, 0], [3, 0, 0]], float)
    ft, fp, phases = rl.fill_still_gaps(t, p)
    # 0-5 s: still; 6-6.5 s: too short to be more than a dropout; 6.5-20 s: a long gap, but the tag moved
    assert phases == [(0, 5 * 10 ** 9)]
    inside = (ft > 0) & (ft < 5e9)
    assert inside.sum() == 99 and np.all(fp[inside] == 0.0)
    assert not np.any((ft > 6.5e9) & (ft < 20e9))


def test_discover_names_logs_and_layouts(datasets):
    names = {r.name: r.group for r in rl.discover(datasets)}
    assert names == {"lab/run1": "lab/run1", "line": "line", "pole": "pole"}


def test_anchors_one_above_another_are_refused_with_the_loaders_message(result):
    (refused,) = result.refused
    assert refused["name"] == "pole" and "one above another" in refused["reason"]


def test_anchors_on_a_line_are_localised_in_the_room_the_suite_gives_them(result):
    """The cell files of the datasets carry no room; the suite adds one on the tag's side of the line
    (`cell_with_room_for_line`), as an integrator's floor plan would, and the fix lands on that side."""
    (line,) = [r for r in result.recordings if r["name"] == "line"]
    rows = line["rows"]
    assert rows["recommended"]["rmse_3d_m"] < 0.2
    assert rows["recommended"]["rmse_3d_m"] <= rows["plain"]["rmse_3d_m"]


def test_each_tick_is_scored_once_calibrated_on_the_other_half(result):
    (rec,) = _lab(result)
    for name, row in rec["rows"].items():
        a, b = row["folds"]
        assert {a["calibrated_on"], b["calibrated_on"]} == {"first half", "second half"}
        assert a["scored_on"] == b["calibrated_on"] and b["scored_on"] == a["calibrated_on"]
        assert row["n_scored"] == a["n_scored"] + b["n_scored"]
    # the still phase (no truth inside it) is scored with the held truth
    assert rec["still_s"] == pytest.approx(6.0, abs=0.05)
    assert rec["rows"]["recommended"]["still"]["n"] > 100


def test_the_calibration_files_a_user_would_have_are_written(result):
    (rec,) = _lab(result)
    assert len(rec["files"]) == 2
    for f in rec["files"]:
        cell = load_cell(f["calibrated_cell"])
        for a in cell.anchors:
            assert a.range_offset_m == pytest.approx(OFFSETS[a.id], abs=0.03)
            assert a.range_offset_sd_m is not None


def test_recommended_beats_the_plain_fix_on_a_clean_synthetic_log(result):
    (rec,) = _lab(result)
    rows = rec["rows"]
    assert set(rows) == {"plain", "wls", "robust-ekf", "recommended"}
    assert rows["recommended"]["rmse_3d_m"] < rows["plain"]["rmse_3d_m"]
    assert rows["recommended"]["still"]["horizontal_bias_m"] < 0.05
    assert [t["target"].split()[0] for t in rec["targets"]] == ["RMSE", "P95", "RMSE", "<=", "95"]


def test_check_targets_uses_the_bigger_gain_where_the_plain_fix_is_poor():
    row = lambda rmse, p95, over=0.0, cov=0.95: {"rmse_3d_m": rmse, "p95_m": p95, "over_0_3m": over, "coverage_95": cov}  # noqa: E731
    poor = rl.check_targets({"plain": row(0.3, 0.5), "wls": row(0.25, 0.4), "recommended": row(0.24, 0.4)})
    assert "25%" in poor[0]["target"] and not poor[0]["pass"] and poor[2]["pass"]
    good = rl.check_targets({"plain": row(0.1, 0.18), "wls": row(0.09, 0.17), "recommended": row(0.084, 0.15, 0.02, 0.8)})
    assert "15%" in good[0]["target"] and good[0]["pass"] and not good[3]["pass"] and not good[4]["pass"]


def test_cli_runs_the_suite_and_writes_its_table(datasets, tmp_path, capsys):
    rc = main(["benchmark", "--suite", "real-logs", "--datasets", str(datasets), "--recordings", "lab/run1",
               "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "#### lab/run1" in out and "| recommended |" in out
    assert (tmp_path / "results.json").is_file() and (tmp_path / "table.md").read_text().count("| plain |") == 1


def test_cli_names_an_unknown_recording(datasets, tmp_path, capsys):
    assert main(["benchmark", "--suite", "real-logs", "--datasets", str(datasets), "--recordings", "nope",
                 "--out", str(tmp_path), "--quiet"]) == 2
    assert "--recordings: none of nope" in capsys.readouterr().err


def test_own_models_are_trained_on_each_calibration_half(datasets, tmp_path):
    pytest.importorskip("torch", reason="PyTorch (training extra) not installed")
    res = rl.run_real_logs(datasets, work_dir=tmp_path, only=["lab/run1"], own_model_epochs=2)
    (rec,) = res.recordings
    row = rec["rows"]["recommended+own-model"]
    assert row["n_scored"] == rec["rows"]["recommended"]["n_scored"]
    assert "given with --model" in rec["descriptions"]["recommended+own-model"]
    models = sorted(p.name for p in (tmp_path / "lab" / "run1").glob("*.onnx"))
    assert models == ["geo-lstm-first-half.onnx", "geo-lstm-second-half.onnx"]
