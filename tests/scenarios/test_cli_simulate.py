import numpy as np
import pytest

from hrc_localizer.cell import load_cell
from hrc_localizer.cli import main
from hrc_localizer.sensor_log import read_sensor_log


def test_list_names_the_scenarios(capsys):
    assert main(["simulate", "--list"]) == 0
    names = capsys.readouterr().out.split()
    assert {"task1", "task2", "task3", "arm1", "arm2", "arm3"} <= set(names)


def test_writes_a_log_and_a_calibrated_cell(tmp_path):
    assert main(["simulate", "--scenario", "task2", "--seed", "3", "--duration", "8", "--out", str(tmp_path)]) == 0
    cell = load_cell(tmp_path / "cell.toml")
    assert cell.anchor_ids == ("A", "B", "C", "D")
    assert any(a.range_offset_m != 0.0 for a in cell.anchors)   # the simulated hardware's offsets, calibrated
    log = read_sensor_log(tmp_path / "log.csv", cell)
    t, p = log.truth()
    assert len(t) == 160 and np.all(np.isfinite(p))
    assert log.has_tag_baro and log.has_base_baro and log.has_imu


def test_same_seed_same_file(tmp_path):
    for d in ("a", "b"):
        assert main(["simulate", "--scenario", "task1", "--seed", "5", "--duration", "3", "--out", str(tmp_path / d)]) == 0
    assert (tmp_path / "a" / "log.csv").read_bytes() == (tmp_path / "b" / "log.csv").read_bytes()


def test_own_cell_with_five_anchors(tmp_path):
    cell = tmp_path / "mine.toml"
    cell.write_text("name = 'mine'\n" + "".join(
        f"[anchors.{k}]\nposition_m = [{x}, {y}, 2.5]\n" for k, x, y in
        (("n1", -2, -2), ("n2", 2, -2), ("n3", 2, 2), ("n4", -2, 2), ("n5", 0, 2.2))) + "[barometer]\nbase_height_m = 2.5\n")
    assert main(["simulate", "--scenario", "task3", "--cell", str(cell), "--duration", "4", "--round-robin",
                 "--out", str(tmp_path / "out")]) == 0
    header = [line for line in (tmp_path / "out" / "log.csv").read_text().splitlines() if not line.startswith("#")][0]
    assert all(f"range_n{i}" in header for i in range(1, 6))


@pytest.mark.parametrize("argv", [
    ["simulate", "--scenario", "task9", "--out", "X"],
    ["simulate", "--scenario", "task1", "--seed", "-1", "--out", "X"],
    ["simulate", "--scenario", "task1", "--cell", "no-such-cell.toml", "--out", "X"],
    ["simulate", "--out", "X"],
])
def test_bad_input_is_one_line_and_exit_2(argv, tmp_path, capsys):
    argv = [str(tmp_path / a) if a == "X" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error" in err


def test_bad_cell_is_refused(tmp_path, capsys):
    cell = tmp_path / "bad.toml"
    cell.write_text("[anchors.A]\nposition_m = [0, 0, 2]\n[anchors.B]\nposition_m = [1, 0, 2]\n")
    assert main(["simulate", "--scenario", "task1", "--cell", str(cell), "--out", str(tmp_path / "o")]) == 2
    assert "anchors" in capsys.readouterr().err
