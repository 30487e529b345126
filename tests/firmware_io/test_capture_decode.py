"""Capture file round trip, truncated files, and the `decode` subcommand on raw and capture files."""
from __future__ import annotations

import json
import random

import pytest

from firmware_io.capture import CaptureRecord, CaptureWriter, decode_record, iter_capture_chunks, read_capture, \
    replay, write_capture_bytes
from firmware_io.corrupt import corrupt_fraction, split_reads
from firmware_io.errors import ParseError
from firmware_io.parsers import jy901, make_parser, nlink
from firmware_io.parsers.tag_frame import TagEncoder
from firmware_io.records import BaroSample, ImuSample, RangeFrame
from hrc_localizer.cli import main


def test_capture_record_layout_literal():
    rec = CaptureRecord(t_ns=258, port="ab", seq=1, data=b"\x55")
    assert rec.encode() == bytes.fromhex("0201000000000000" "01000000" "0200" "01000000") + b"ab\x55"
    assert decode_record(rec.encode()) == rec
    with pytest.raises(ParseError):
        decode_record(rec.encode()[:-1])


def test_capture_file_round_trip_and_truncation(tmp_path):
    recs = [CaptureRecord(t_ns=i * 10, port="imu" if i % 2 else "tag", seq=i // 2, data=bytes([i]) * i) for i in range(9)]
    path = tmp_path / "c.cap"
    with CaptureWriter(path) as w:
        for r in recs:
            w.write(r)
    assert list(read_capture(path)) == recs
    blob = path.read_bytes()
    assert list(read_capture(blob[:-3])) == recs[:-1]  # cut mid-record by a crash: the rest survives
    assert list(iter_capture_chunks(blob, port="tag")) == [(r.t_ns, r.data) for r in recs if r.port == "tag"]
    with pytest.raises(ParseError):
        list(read_capture(b"not a capture"))


def test_replay_of_capture_reproduces_parsing_bit_for_bit():
    rng = random.Random(3)
    enc = TagEncoder()
    fr = RangeFrame(t_ns=0, ranges_m={"0": 1.0, "1": 2.0})
    stream = b"".join(enc.encode(i, fr, BaroSample(0, "tag", 1e5 + i, 20.0)) for i in range(30))
    damaged, _ = corrupt_fraction(stream, rng, 0.01)
    recs = [CaptureRecord(t_ns=1000 * k, port="tag", seq=k, data=c) for k, c in enumerate(split_reads(damaged, rng, 40))]
    first = replay(read_capture(write_capture_bytes(recs)), {"tag": make_parser("tag")})
    second = replay(recs, {"tag": make_parser("tag")})
    assert repr(first) == repr(second) and len(first) > 30


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, [json.loads(line) for line in out.splitlines() if line.strip()], err


def test_decode_raw_jy901_file_with_corruption(tmp_path, capsys):
    frames = [jy901.encode_words(0x51, (1024, -512, 2048, 2500)) for _ in range(500)]
    data, touched = corrupt_fraction(b"".join(frames), random.Random(1), 0.01)
    untouched = 500 - len({i // 11 for i in touched})
    (tmp_path / "jy.bin").write_bytes(data)
    code, lines, _ = _run(capsys, "decode", "--protocol", "jy901", str(tmp_path / "jy.bin"))
    assert code == 0
    summary = lines[-1]
    assert set(summary) == {"frames", "bad_checksum", "skipped_bytes"}
    assert summary["frames"] == len(lines) - 1 >= 0.98 * untouched
    assert lines[0]["kind"] == "acc" and lines[0]["acc_mps2"][2] == pytest.approx(9.80665)
    assert summary["frames"] * 11 + summary["skipped_bytes"] == len(data)


def test_decode_capture_file_uses_recorded_times_and_port_filter(tmp_path, capsys):
    fr = RangeFrame(t_ns=0, ranges_m={"0": 1.25})
    recs = [CaptureRecord(t_ns=5, port="uwb", seq=0, data=nlink.encode_node_frame2(fr)),
            CaptureRecord(t_ns=6, port="imu", seq=0, data=jy901.encode_imu_sample(ImuSample(0, (0.0, 0.0, 9.8))))]
    (tmp_path / "c.cap").write_bytes(write_capture_bytes(recs))
    code, lines, _ = _run(capsys, "decode", "--protocol", "nlink", "--port", "uwb", str(tmp_path / "c.cap"))
    assert code == 0 and lines[0]["t_ns"] == 5 and lines[0]["ranges_m"] == {"0": 1.25}
    assert lines[-1] == {"frames": 1, "bad_checksum": 0, "skipped_bytes": 0}


@pytest.mark.parametrize("protocol", ["jy901", "ms5611", "nlink", "dwm1001-lec", "trek1000", "tag", "base"])
def test_decode_every_protocol_on_garbage_exits_zero(tmp_path, capsys, protocol):
    (tmp_path / "g.bin").write_bytes(random.Random(0).randbytes(3000))
    code, lines, _ = _run(capsys, "decode", "--protocol", protocol, str(tmp_path / "g.bin"), "--errors")
    assert code == 0 and set(lines[-1]) == {"frames", "bad_checksum", "skipped_bytes"}


def test_decode_bad_input_is_one_line(tmp_path, capsys):
    code = main(["decode", "--protocol", "jy901", str(tmp_path / "missing.bin")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        main(["decode", "--protocol", "nmea", str(tmp_path / "missing.bin")])
