"""Property-based tests (hypothesis) on the cell file and CSV sensor log parsers."""
from __future__ import annotations

import math
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from firmware_io.records import BaroSample, ImuSample, RangeFrame, TruthSample
from hrc_localizer.cell import ANCHOR_ID, parse_cell
from hrc_localizer.errors import InputError
from hrc_localizer.sensor_log import read_sensor_log, write_sensor_log
from tests.hrc_localizer import synth as S

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

anchor_ids = st.from_regex(ANCHOR_ID, fullmatch=True).filter(lambda s: len(s) <= 12)
coord = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
offset = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
printable_name = st.text(alphabet=string.ascii_letters + string.digits + " _-.'\"\\/", max_size=20)


@st.composite
def cells(draw, name=printable_name):
    """Valid cells: 3-8 anchors around a circle (never collinear), random heights, offsets, barometer."""
    ids = draw(st.lists(anchor_ids, min_size=3, max_size=8, unique=True))
    n = len(ids)
    radius = draw(st.floats(1.0, 20.0))
    cx, cy = draw(coord), draw(coord)
    lines = [f"name = {S_toml(draw(name))}"]
    for k, a in enumerate(ids):
        ang = 2 * math.pi * k / n + draw(st.floats(-0.2, 0.2))
        z = draw(st.floats(-3.0, 5.0))
        lines.append(f"[anchors.{a}]")
        lines.append(f"position_m = [{cx + radius * math.cos(ang)!r}, {cy + radius * math.sin(ang)!r}, {z!r}]")
        if draw(st.booleans()):
            lines.append(f"range_offset_m = {draw(offset)!r}")
        if draw(st.booleans()):
            lines.append(f"range_offset_sd_m = {draw(st.floats(0.0, 0.5))!r}")
        if draw(st.booleans()):
            lines.append(f"range_sd_m = {draw(st.floats(0.001, 1.0))!r}")
    baro = draw(st.sampled_from(["none", "base", "start", "both"]))
    if baro != "none":
        lines.append("[barometer]")
        if baro in ("base", "both"):
            lines.append(f"base_height_m = {draw(st.floats(-5, 5))!r}")
        if baro in ("start", "both"):
            lines.append(f"start_height_m = {draw(st.floats(-5, 5))!r}")
    if draw(st.booleans()):
        # a robot inside the anchors' circle (a base far outside the cell is refused: test_bad_input)
        rx, ry = cx + draw(st.floats(-0.5, 0.5)) * radius, cy + draw(st.floats(-0.5, 0.5)) * radius
        lines += ["[robot]", f"base_position_m = [{rx!r}, {ry!r}, 0.75]", "base_rpy_deg = [0.0, 0.0, -90.0]"]
    if draw(st.booleans()):
        lines += ["[devices.uwb]", 'port = "/dev/ttyUSB0"', "baud = 921600", 'protocol = "nlink"']
    return "\n".join(lines) + "\n"


def S_toml(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def assert_cells_equal(a, b):
    assert a.name == b.name
    assert a.anchor_ids == b.anchor_ids
    for x, y in zip(a.anchors, b.anchors):
        assert x.position_m == y.position_m                       # exact (repr round trip)
        assert x.range_offset_m == pytest.approx(y.range_offset_m, abs=5.1e-5)   # written to 0.1 mm
        assert (x.range_offset_sd_m is None) == (y.range_offset_sd_m is None)
        if x.range_offset_sd_m is not None:
            assert x.range_offset_sd_m == pytest.approx(y.range_offset_sd_m, abs=5.1e-5)
        assert x.range_sd_m == pytest.approx(y.range_sd_m, abs=5.1e-5)
    assert a.barometer == b.barometer
    assert a.robot == b.robot
    assert a.devices == b.devices


@FAST
@given(cells())
def test_cell_toml_round_trip(text):
    cell = parse_cell(text, source="gen.toml")
    again = parse_cell(cell.to_toml(), source="again.toml")
    assert_cells_equal(cell, again)
    # and a second round trip is exact
    assert parse_cell(again.to_toml()).to_toml() == again.to_toml()


@FAST
@given(cells(), st.dictionaries(st.integers(0, 7), st.tuples(offset, st.floats(0.0, 0.1), st.floats(0.01, 0.5))))
def test_with_offsets_round_trip(text, new):
    cell = parse_cell(text)
    offsets = {cell.anchor_ids[k % len(cell.anchor_ids)]: v for k, v in new.items()}
    cal = cell.with_offsets(offsets)
    again = parse_cell(cal.to_toml())
    assert_cells_equal(cal, again)
    for a in again.anchors:
        if a.id in offsets:
            assert a.range_offset_m == pytest.approx(offsets[a.id][0], abs=5.1e-5)


def test_cell_name_with_newline_round_trips():
    text = 'name = "a\\nb"\n[anchors.A]\nposition_m = [0, 0, 1]\n[anchors.B]\nposition_m = [1, 0, 1]\n' \
           '[anchors.C]\nposition_m = [0, 1, 1]\n'
    cell = parse_cell(text)
    assert parse_cell(cell.to_toml()).name == "a\nb"


# the paper cell with an offset and a robot table, as seed text for the mutation tests
VALID_CELL = S.PAPER_CELL_TOML.replace("[anchors.B]", "range_offset_m = -0.2\n[anchors.B]") + \
    "[robot]\nbase_position_m = [0.0, 0.6, 0.75]\n"
MUTATION_CHARS = "[]=\".,-+#\n 0123456789eEinfatrueABC_{}'\\\t"


@st.composite
def mutated(draw, text, alphabet=MUTATION_CHARS):
    s = list(text)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["delete", "insert", "replace", "dup-line"]))
        i = draw(st.integers(0, max(len(s) - 1, 0)))
        if op == "delete" and s:
            del s[i]
        elif op == "insert":
            s.insert(i, draw(st.sampled_from(alphabet)))
        elif op == "replace" and s:
            s[i] = draw(st.sampled_from(alphabet))
        else:
            lines = "".join(s).split("\n")
            j = i % len(lines)
            lines.insert(j, lines[j])
            s = list("\n".join(lines))
    return "".join(s)


def only_input_error(fn):
    try:
        fn()
    except InputError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg
        return exc
    return None


@settings(max_examples=150, deadline=None)
@given(mutated(VALID_CELL))
def test_mutated_cell_text_only_raises_input_error(text):
    exc = only_input_error(lambda: parse_cell(text, source="m.toml"))
    if exc is not None:
        assert str(exc).startswith("m.toml")


@settings(max_examples=80, deadline=None)
@given(st.text(max_size=200))
def test_garbage_cell_text_only_raises_input_error(text):
    only_input_error(lambda: parse_cell(text, source="g.toml"))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False) | st.integers(-10**30, 10**30), min_size=3, max_size=3))
def test_extreme_anchor_coordinates_only_raise_input_error(xyz):
    text = f'[anchors.A]\nposition_m = [{xyz[0]!r}, {xyz[1]!r}, {xyz[2]!r}]\n[anchors.B]\nposition_m = [1, 0, 1]\n' \
           '[anchors.C]\nposition_m = [0, 1, 1]\n'
    only_input_error(lambda: parse_cell(text))


# --- sensor log ----------------------------------------------------------------------------------------------

LOG_IDS = ["A", "B", "C", "D"]
t_step_us = st.integers(0, 200_000)
rng_m = st.floats(-5.0, 60.0, allow_nan=False).map(lambda v: round(v, 4))
pa = st.floats(80_000.0, 110_000.0).map(lambda v: round(v, 2))
acc = st.floats(-100.0, 100.0).map(lambda v: round(v, 5))
small = st.floats(-10.0, 10.0).map(lambda v: round(v, 6))


@st.composite
def record_streams(draw):
    n = draw(st.integers(1, 25))
    t_us = 0
    recs = [RangeFrame(0, {"A": 1.0})]
    with_temp = draw(st.booleans())
    for _ in range(n):
        t_us += draw(t_step_us)
        t_ns = t_us * 1000
        kind = draw(st.sampled_from(["range", "tag", "base", "imu", "truth"]))
        if kind == "range":
            ids = draw(st.lists(st.sampled_from(LOG_IDS), min_size=1, max_size=4, unique=True))
            rssi = {a: round(draw(st.floats(-110, -40)), 1) for a in ids} if draw(st.booleans()) else {}
            recs.append(RangeFrame(t_ns, {a: draw(rng_m) for a in ids}, rssi))
        elif kind in ("tag", "base"):
            recs.append(BaroSample(t_ns, kind, draw(pa), round(draw(st.floats(-20, 60)), 2) if with_temp else None))
        elif kind == "imu":
            gyro = tuple(draw(small) for _ in range(3)) if draw(st.booleans()) else None
            quat = tuple(draw(st.floats(-1, 1).map(lambda v: round(v, 6))) for _ in range(4)) if draw(st.booleans()) else None
            recs.append(ImuSample(t_ns, tuple(draw(acc) for _ in range(3)), gyro, quat))
        else:
            recs.append(TruthSample(t_ns, tuple(round(draw(st.floats(-10, 10)), 4) for _ in range(3))))
    return recs


def record_key(r):
    if isinstance(r, RangeFrame):
        return ("range", r.t_ns, dict(r.ranges_m), dict(r.rssi_dbm))
    if isinstance(r, BaroSample):
        return ("baro", r.t_ns, r.location, r.pressure_pa, r.temp_c)
    if isinstance(r, ImuSample):
        return ("imu", r.t_ns, r.acc_mps2, r.gyro_radps, r.quat_wxyz)
    return ("truth", r.t_ns, r.p_m)


@FAST
@given(record_streams())
def test_sensor_log_write_read_round_trip(tmp_path_factory, recs):
    path = tmp_path_factory.mktemp("rt") / "log.csv"
    write_sensor_log(path, recs, anchor_ids=LOG_IDS, comments=["generated"])
    log = read_sensor_log(path, S.make_cell(S.PAPER_ANCHORS))
    assert [record_key(r) for r in log.records] == [record_key(r) for r in recs]
    assert log.has_imu == any(isinstance(r, ImuSample) for r in recs)
    assert log.has_tag_baro == any(isinstance(r, BaroSample) and r.location == "tag" for r in recs)
    assert log.has_base_baro == any(isinstance(r, BaroSample) and r.location == "base" for r in recs)


def _valid_log_text() -> str:
    import tempfile
    from pathlib import Path
    recs = S.generate(S.PAPER_ANCHORS, S.circle((0, 0, 1), 1.0, 10.0),
                      S.SynthConfig(duration_s=0.3, range_sd_m=0.05, baro_sd_pa=1.0, imu_quat=True, rssi=True,
                                    round_robin=True))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.csv"
        write_sensor_log(p, recs, anchor_ids=list(S.PAPER_ANCHORS), comments=["synthetic"])
        return p.read_text()


VALID_LOG = _valid_log_text()
CSV_CHARS = ",.-+e\n#0123456789 abcnfi\"\r\t_" + "\x00\u00e9"


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutated(VALID_LOG, CSV_CHARS))
def test_mutated_sensor_log_only_raises_input_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("mut") / "m.csv"
    path.write_text(text, encoding="utf-8")
    exc = only_input_error(lambda: read_sensor_log(path, S.make_cell(S.PAPER_ANCHORS)))
    if exc is not None:
        assert "m.csv" in str(exc)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_random_bytes_sensor_log_only_raises_input_error(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("bin") / "b.csv"
    path.write_bytes(b"t_s,range_A,range_B,range_C\n" + data)
    only_input_error(lambda: read_sensor_log(path, S.make_cell(S.PAPER_ANCHORS)))


def test_valid_log_fixture_parses():
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "v.csv"
        p.write_text(VALID_LOG)
        log = read_sensor_log(p, S.make_cell(S.PAPER_ANCHORS))
    assert log.has_imu and log.has_tag_baro and log.has_base_baro
    assert np.all(np.diff([r.t_ns for r in log.records]) >= 0)
