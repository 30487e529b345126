"""Bad input through `hrc_localizer.cli.main`: exit 2, one line on stderr naming the file and the
line / column / key, never a traceback. The cases of ../shared/checks/contract.py plus more."""
from __future__ import annotations

import re

import pytest

from hrc_localizer.cli import EXIT_BAD_INPUT, main
from hrc_localizer.errors import InputError
from hrc_localizer.sensor_log import read_sensor_log
from tests.hrc_localizer import synth as S

CELL = S.PAPER_CELL_TOML
HEADER = "t_s,range_A,range_B,range_C,range_D,p_tag_pa,p_base_pa"
ROW = "3.5,3.6,3.7,3.8,101300,101310"
GOOD = "\n".join([HEADER, f"0.0,{ROW}", f"0.1,{ROW}"])

CELLS = {
    "cell": CELL,
    "two": CELL.split("[anchors.C]")[0] + "[barometer]\nbase_height_m = 1.914\n",
    "typo": CELL.replace("base_height_m", "base_hieght_m"),
    "badid": CELL.replace("[anchors.D]", '[anchors."D 1"]'),
    "pos2": CELL.replace("position_m = [2.485, 2.485, 1.914]", "position_m = [2.485, 2.485]"),
    "collinear": CELL.replace("[2.485, 2.485, 1.914]", "[0.0, -2.485, 1.914]").replace("[-2.485, 2.485, 1.914]", "[1.0, -2.485, 1.914]"),
    "toplevel": "colour = \"red\"\n" + CELL,
    "badtoml": CELL + "[anchors.E\n",
    "stringpos": CELL.replace("[-2.485, -2.485, 1.914]", '"here"'),
}

# name: (log text, cell, regex the message must match besides the file name)
CASES = {
    # contract.py
    "non-numeric cell": ("\n".join([HEADER] + [f"0.{i},{ROW}" for i in range(4)] + ["0.5,3.5,abc,3.7,3.8,101300,101310"]),
                         "cell", r"log\.csv:6: column 'range_B'.*abc"),
    "time going backwards": ("\n".join([HEADER, f"1.0,{ROW}", f"1.1,{ROW}", f"0.9,{ROW}"]), "cell", r"log\.csv:4: column 't_s'.*backwards"),
    "fewer than 3 anchors": (GOOD, "two", r"cell\.toml: key 'anchors'.*at least 3 anchors"),
    "unknown cell key": (GOOD, "typo", r"cell\.toml: key 'barometer\.base_hieght_m'.*unknown"),
    "no usable sensors": ("t_s,true_x_m,true_y_m,true_z_m\n0.0,0,0,1\n0.1,0,0,1", "cell", r"log\.csv: .*(range|sensor)"),
    "unknown column": ("\n".join([HEADER + ",bogus_col", f"0.0,{ROW},1"]), "cell", r"log\.csv:1: column 'bogus_col'"),
    "row with extra fields": ("\n".join([HEADER, f"0.0,{ROW}", f"0.1,{ROW},7,8"]), "cell", r"log\.csv:3: .*fields"),
    # more
    "empty file": ("", "cell", r"log\.csv: .*empty"),
    "header only": (HEADER, "cell", r"log\.csv: .*no UWB ranges"),
    "comments only": ("# a comment\n# another\n", "cell", r"log\.csv: .*empty"),
    "duplicate column": (HEADER + ",range_A\n" + f"0.0,{ROW},3.6", "cell", r"log\.csv:1: column 'range_A'.*duplicate"),
    "partial acc group": (HEADER + ",acc_x_mps2,acc_y_mps2\n" + f"0.0,{ROW},0,0", "cell", r"log\.csv:1: .*acc.*acc_z_mps2"),
    "partial acc values": (HEADER + ",acc_x_mps2,acc_y_mps2,acc_z_mps2\n" + f"0.0,{ROW},0,0,9.8\n0.1,{ROW},0,,9.8", "cell",
                           r"log\.csv:3: column 'acc_y_mps2'"),
    "non-finite value": ("\n".join([HEADER, f"0.0,{ROW}", "0.1,3.5,inf,3.7,3.8,101300,101310"]), "cell",
                         r"log\.csv:3: column 'range_B'.*finite"),
    "nan value": ("\n".join([HEADER, "0.0,3.5,3.6,3.7,3.8,nan,101310"]), "cell", r"log\.csv:2: column 'p_tag_pa'.*finite"),
    "negative pressure": ("\n".join([HEADER, f"0.0,{ROW}", "0.1,3.5,3.6,3.7,3.8,-101300,101310"]), "cell",
                          r"log\.csv:3: column 'p_tag_pa'.*positive"),
    "empty t_s": ("\n".join([HEADER, f"0.0,{ROW}", ",3.5,3.6,3.7,3.8,101300,101310"]), "cell", r"log\.csv:3: column 't_s'"),
    "no t_s column": ("range_A,range_B,range_C\n1,2,3", "cell", r"log\.csv:1: .*t_s"),
    "header line after comments": ("# c1\n# c2\n" + HEADER + ",wat\n" + f"0.0,{ROW},1", "cell", r"log\.csv:3: column 'wat'"),
    "gyro without acc": (HEADER + ",acc_x_mps2,acc_y_mps2,acc_z_mps2,gyro_x_radps,gyro_y_radps,gyro_z_radps\n"
                         + f"0.0,{ROW},,,,0.1,0.1,0.1", "cell", r"log\.csv:2: .*gyro"),
    "anchor id with bad characters": (GOOD, "badid", r"cell\.toml: key 'anchors\.D 1'"),
    "position with 2 numbers": (GOOD, "pos2", r"cell\.toml: key 'anchors\.C\.position_m'.*three"),
    "position not a list": (GOOD, "stringpos", r"cell\.toml: key 'anchors\.A\.position_m'"),
    "collinear anchors": (GOOD, "collinear", r"cell\.toml: key 'anchors'.*collinear"),
    "unknown top-level key": (GOOD, "toplevel", r"cell\.toml: key 'colour'.*unknown"),
    "invalid TOML": (GOOD, "badtoml", r"cell\.toml: .*TOML.*line"),
}


@pytest.fixture
def files(tmp_path):
    for name, text in CELLS.items():
        (tmp_path / f"{name}.toml").write_text(text)
    return tmp_path


def _locate(tmp, log_text, cell, capsys):
    log = tmp / "log.csv"
    log.write_text(log_text + ("\n" if log_text else ""))
    # every cell variant is written as cell.toml in its own directory so the message names 'cell.toml'
    d = tmp / cell
    d.mkdir(exist_ok=True)
    (d / "cell.toml").write_text(CELLS[cell])
    rc = main(["locate", str(log), "--cell", str(d / "cell.toml"), "--out", str(tmp / "o.csv"), "--method", "wls"])
    err = capsys.readouterr().err
    return rc, err


@pytest.mark.parametrize("case", CASES)
def test_locate_rejects_bad_input(case, files, capsys):
    text, cell, want = CASES[case]
    rc, err = _locate(files, text, cell, capsys)
    assert rc == EXIT_BAD_INPUT, err
    lines = [l for l in err.splitlines() if l.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert re.search(want, lines[0]), lines[0]
    assert not (files / "o.csv").exists()


def test_locate_missing_files(files, capsys):
    rc = main(["locate", str(files / "missing.csv"), "--cell", str(files / "cell.toml"), "--out", str(files / "o.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "missing.csv" in err and "Traceback" not in err
    (files / "log.csv").write_text(GOOD + "\n")
    rc = main(["locate", str(files / "log.csv"), "--cell", str(files / "nope.toml"), "--out", str(files / "o.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "nope.toml" in err and len(err.strip().splitlines()) == 1


def test_locate_unknown_method(files, capsys):
    (files / "log.csv").write_text(GOOD + "\n")
    rc = main(["locate", str(files / "log.csv"), "--cell", str(files / "cell.toml"), "--method", "magic",
               "--out", str(files / "o.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "magic" in err and "sgl" in err


@pytest.mark.parametrize("rate", ["-3", "abc"])
def test_locate_bad_rate(rate, files, capsys):
    (files / "log.csv").write_text(GOOD + "\n")
    try:
        rc = main(["locate", str(files / "log.csv"), "--cell", str(files / "cell.toml"), "--rate-hz", rate,
                   "--out", str(files / "o.csv")])
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT
    assert "rate" in err and "Traceback" not in err


def test_not_utf8(files, capsys):
    (files / "log.csv").write_bytes(b"t_s,range_A\n0.0,\xff\xfe\n")
    rc = main(["locate", str(files / "log.csv"), "--cell", str(files / "cell.toml"), "--out", str(files / "o.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "log.csv" in err and "UTF-8" in err


def test_input_error_attributes(files):
    p = files / "log.csv"
    p.write_text("\n".join([HEADER, f"0.0,{ROW}", "0.1,3.5,abc,3.7,3.8,101300,101310"]) + "\n")
    with pytest.raises(InputError) as exc:
        read_sensor_log(p, S.make_cell(S.PAPER_ANCHORS))
    assert exc.value.line == 3 and exc.value.column == "range_B" and exc.value.file == str(p)


def test_ignored_range_columns_are_reported(files, capsys):
    (files / "log.csv").write_text("\n".join([HEADER + ",range_Z", f"0.0,{ROW},2.0", f"0.1,{ROW},2.0"]) + "\n")
    rc = main(["locate", str(files / "log.csv"), "--cell", str(files / "cell.toml"), "--method", "wls",
               "--out", str(files / "o.csv")])
    err = capsys.readouterr().err
    assert rc == 0
    assert "range_Z" in err and "ignor" in err


def test_evaluate_bad_inputs(files, capsys):
    (files / "est.csv").write_text("a,b,c\n1,2,3\n")
    (files / "truth.csv").write_text("t_s,true_x_m,true_y_m,true_z_m\n0,0,0,1\n")
    rc = main(["evaluate", str(files / "est.csv"), "--truth", str(files / "truth.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "est.csv:1" in err
    (files / "est.csv").write_text("t_s,x_m,y_m,z_m,cov_xx,cov_xy,cov_xz,cov_yy,cov_yz,cov_zz,status\n"
                                   "0.0,0,0,1,1,0,0,1,0,1,fine\n")
    rc = main(["evaluate", str(files / "est.csv"), "--truth", str(files / "truth.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "est.csv:2" in err and "status" in err
    (files / "notruth.csv").write_text(GOOD + "\n")
    (files / "est.csv").write_text("t_s,x_m,y_m,z_m,cov_xx,cov_xy,cov_xz,cov_yy,cov_yz,cov_zz,status\n"
                                   "0.0,0,0,1,1,0,0,1,0,1,ok\n")
    rc = main(["evaluate", str(files / "est.csv"), "--truth", str(files / "notruth.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "notruth.csv" in err and "truth" in err


def test_calibrate_without_truth(files, capsys):
    (files / "log.csv").write_text(GOOD + "\n")
    rc = main(["calibrate", str(files / "log.csv"), "--cell", str(files / "cell.toml"), "--out", str(files / "c2.toml")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "log.csv" in err and "truth" in err
    assert not (files / "c2.toml").exists()
