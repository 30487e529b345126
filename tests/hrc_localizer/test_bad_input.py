"""Bad input through `hrc_localizer.cli.main`: exit 2, one line on stderr naming the file and the
line / column / key, never a traceback. The error cases of docs/formats.md sections 1-3 plus more."""
from __future__ import annotations

import dataclasses
import json
import re

import pytest

from firmware_io.records import TruthSample
from hrc_localizer.cli import EXIT_BAD_INPUT, main
from hrc_localizer.errors import InputError
from hrc_localizer.estimate_csv import read_estimates
from hrc_localizer.sensor_log import read_sensor_log, write_sensor_log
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
    # anchors on the room's south wall: with the [room] they are accepted (tests/hrc_localizer/test_anchor_line.py)
    "collinear": CELL.split("[room]")[0].replace("[2.485, 2.485, 1.914]", "[0.0, -2.485, 1.914]").replace("[-2.485, 2.485, 1.914]", "[1.0, -2.485, 1.914]"),
    "toplevel": "colour = \"red\"\n" + CELL,
    "badtoml": CELL + "[anchors.E\n",
    "stringpos": CELL.replace("[-2.485, -2.485, 1.914]", '"here"'),
}

# name: (log text, cell, regex the message must match besides the file name)
CASES = {
    # the error cases of docs/formats.md sections 1-2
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


# --- issue 14: clear errors where tracebacks or silent success were -------------------------------------

EST_HEADER = "t_s,x_m,y_m,z_m,cov_xx,cov_xy,cov_xz,cov_yy,cov_yz,cov_zz,status\n"


def _one_error_line(err: str) -> str:
    lines = [l for l in err.splitlines() if l.strip()]
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A 20 s synthetic log with truth, its estimates (wls) and the paper cell."""
    d = tmp_path_factory.mktemp("clean")
    (d / "cell.toml").write_text(CELL)
    recs = S.generate(S.PAPER_ANCHORS, S.circle((0.0, 0.0, 1.0), 1.0, 10.0), S.SynthConfig(duration_s=20.0, seed=4, range_sd_m=0.03))
    write_sensor_log(d / "log.csv", recs, anchor_ids=list(S.PAPER_ANCHORS))
    assert main(["locate", str(d / "log.csv"), "--cell", str(d / "cell.toml"), "--method", "wls", "--out", str(d / "est.csv")]) == 0
    return d, recs


def _write_mcap(path, records, chunk_size=4096):
    """Sensor records as a recording with the runtime's topics and JSON messages, in small LZ4 chunks (as
    the runtime writes them)."""
    import json as _json

    from mcap.writer import CompressionType, Writer

    from hrc_localizer.runtime import topics as T
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType.LZ4)
        w.start()
        channels = {}
        for r in records:
            topic = T.TRUTH if isinstance(r, TruthSample) else T.sensor_topic(r)
            if topic not in channels:
                name, schema = T.schema_for(topic)
                sid = w.register_schema(name, "jsonschema", _json.dumps(schema).encode())
                channels[topic] = w.register_channel(topic, "json", sid)
            msg = T.truth_msg(r) if topic == T.TRUTH else T.sensor_msg(topic, r)
            w.add_message(channels[topic], r.t_ns, T.message_bytes(topic, msg), r.t_ns)
        w.finish()


@pytest.fixture(scope="module")
def recording(clean, tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    _write_mcap(d / "r.mcap", clean[1])
    return d / "r.mcap"


def test_evaluate_refuses_a_recording_or_binary_file_as_estimates(clean, recording, tmp_path, capsys):
    d, _ = clean
    (tmp_path / "bin.dat").write_bytes(bytes(range(256)) * 4)
    for est, want in ((recording, "is an MCAP recording, not an estimate CSV"), (tmp_path / "bin.dat", "not a UTF-8 text file")):
        assert main(["evaluate", str(est), "--truth", str(d / "log.csv")]) == EXIT_BAD_INPUT
        assert want in _one_error_line(capsys.readouterr().err)


def test_evaluate_truth_from_a_recording_binary_or_fake_mcap(clean, recording, tmp_path, capsys):
    d, _ = clean
    assert main(["evaluate", str(d / "est.csv"), "--truth", str(recording), "--json"]) == 0  # an MCAP truth is legal
    from_mcap = json.loads(capsys.readouterr().out)
    assert main(["evaluate", str(d / "est.csv"), "--truth", str(d / "log.csv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rmse_3d_m"] == pytest.approx(from_mcap["rmse_3d_m"], abs=1e-5)  # the CSV holds 0.1 mm
    (tmp_path / "bin.dat").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "fake.mcap").write_bytes(b"PK\x03\x04 a zip file, not a recording")
    for truth, want in ((tmp_path / "bin.dat", "bin.dat: not a UTF-8 text file"),
                        (tmp_path / "fake.mcap", "fake.mcap: not an MCAP recording")):
        assert main(["evaluate", str(d / "est.csv"), "--truth", str(truth)]) == EXIT_BAD_INPUT
        assert want in _one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("shift_s, want", [(1000.0, r"do not overlap in time"), (1e12, r":\d+: column 't_s': time .* beyond")])
def test_evaluate_truth_shifted_in_time(clean, tmp_path, capsys, shift_s, want):
    d, recs = clean
    shifted = [dataclasses.replace(r, t_ns=r.t_ns + int(1000 * 1e9)) for r in recs if isinstance(r, TruthSample)]
    write_sensor_log(tmp_path / "truth.csv", shifted, anchor_ids=[])
    if shift_s > 1000.0:  # 1e12 s cannot even be held in int64 ns: write the text directly
        text = (tmp_path / "truth.csv").read_text().splitlines()
        text = [text[0]] + [f"{float(l.split(',')[0]) + shift_s - 1000.0}," + l.split(",", 1)[1] for l in text[1:]]
        (tmp_path / "truth.csv").write_text("\n".join(text) + "\n")
    assert main(["evaluate", str(d / "est.csv"), "--truth", str(tmp_path / "truth.csv")]) == EXIT_BAD_INPUT
    assert re.search(want, _one_error_line(capsys.readouterr().err))


def test_a_csv_with_a_utf8_bom_is_read(clean, tmp_path, capsys):
    d, _ = clean
    for name in ("log.csv", "est.csv"):
        (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + (d / name).read_bytes())
    assert main(["locate", str(tmp_path / "log.csv"), "--cell", str(d / "cell.toml"), "--method", "wls",
                 "--out", str(tmp_path / "est2.csv")]) == 0
    assert main(["evaluate", str(tmp_path / "est.csv"), "--truth", str(tmp_path / "log.csv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rmse_3d_m"] < 0.1


@pytest.mark.parametrize("n", ["0", "-3", "2.5"])
def test_bench_needs_a_positive_count_before_any_work(n, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "-n", n])
    assert exc.value.code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "-n" in err and "[1/" not in err  # refused before the first stage ran


@pytest.mark.parametrize("rate", ["1e6", "0.5", "1001"])
def test_locate_rate_is_bounded(rate, clean, capsys):
    d, _ = clean
    with pytest.raises(SystemExit) as exc:
        main(["locate", str(d / "log.csv"), "--cell", str(d / "cell.toml"), "--rate-hz", rate, "--out", str(d / "x.csv")])
    assert exc.value.code == EXIT_BAD_INPUT and "between 1 and 1000" in capsys.readouterr().err


def test_locate_with_no_position_at_all_fails_and_keeps_the_estimates(files, capsys):
    (files / "log.csv").write_text("t_s,range_A,range_B\n0.0,1.0,2.0\n0.5,1.0,2.0\n1.0,1.1,2.1\n")  # 2 anchors: no fix
    rc = main(["locate", str(files / "log.csv"), "--cell", str(files / "cell.toml"), "--method", "wls",
               "--out", str(files / "o.csv")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and "no tick produced a position (all 21 lost)" in err
    assert len((files / "o.csv").read_text().splitlines()) == 22  # written anyway, for inspection


def test_locate_warns_when_many_ticks_are_lost(clean, tmp_path, capsys):
    d, recs = clean
    from firmware_io.records import RangeFrame
    gap = [r for r in recs if not (isinstance(r, RangeFrame) and 5e9 <= r.t_ns < 10e9)]  # 5 s without ranges
    write_sensor_log(tmp_path / "gap.csv", gap, anchor_ids=list(S.PAPER_ANCHORS))
    assert main(["locate", str(tmp_path / "gap.csv"), "--cell", str(d / "cell.toml"), "--method", "wls",
                 "--out", str(tmp_path / "o.csv")]) == 0
    assert re.search(r"warning: \d+ of 401 ticks \(\d+\.\d %\) are lost", capsys.readouterr().err)


def test_locate_on_a_truncated_recording_says_what_was_lost(clean, recording, tmp_path, capsys):
    d, _ = clean
    data = recording.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    assert main(["locate", str(tmp_path / "cut.mcap"), "--cell", str(d / "cell.toml"), "--method", "wls",
                 "--out", str(tmp_path / "o.csv")]) == 0
    err = capsys.readouterr().err
    m = re.search(r"warning: .*cut\.mcap: read up to log time (\d+\.\d+) s; the rest is lost", err)
    assert m and 5.0 < float(m.group(1)) < 15.0, err


def test_locate_on_a_recording_with_a_flipped_bit_stops_at_the_bad_chunk(clean, recording, tmp_path, capsys):
    from mcap.reader import make_reader
    d, _ = clean
    data = bytearray(recording.read_bytes())
    with open(recording, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    middle = chunks[len(chunks) // 2]
    data[middle.chunk_start_offset + middle.chunk_length - 40] ^= 0x04  # one bit inside the chunk's records
    (tmp_path / "flip.mcap").write_bytes(bytes(data))
    assert main(["locate", str(tmp_path / "flip.mcap"), "--cell", str(d / "cell.toml"), "--method", "wls",
                 "--out", str(tmp_path / "o.csv")]) == 0
    err = capsys.readouterr().err
    m = re.search(r"read up to log time (\d+\.\d+) s of (\d+\.\d+) s in flip\.mcap; the rest is lost \(flip\.mcap: ", err)
    assert m, err
    assert float(m.group(1)) <= middle.message_start_time * 1e-9 and float(m.group(2)) > 19.0
    est = read_estimates(tmp_path / "o.csv")
    assert est.t_ns.max() <= middle.message_start_time + 50_000_000  # nothing located from the damaged chunk on


def test_a_file_named_mcap_that_is_not_one(files, capsys):
    (files / "x.mcap").write_bytes(b"\x00" * 100)
    rc = main(["locate", str(files / "x.mcap"), "--cell", str(files / "cell.toml"), "--out", str(files / "o.csv")])
    assert rc == EXIT_BAD_INPUT and "not an MCAP recording" in _one_error_line(capsys.readouterr().err)
