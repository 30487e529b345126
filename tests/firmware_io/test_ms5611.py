"""MS5611 arithmetic (datasheet example, CRC4, second order, inverse) and the bridge line parser."""
from __future__ import annotations

import functools
import operator

import pytest
from hypothesis import given, settings, strategies as st

from firmware_io.errors import ParseError, ParseErrorEvent
from firmware_io.parsers import ms5611
from firmware_io.parsers.ms5611_lines import Ms5611LineParser, Ms5611Prom, encode_prom, encode_raw, encode_sample
from firmware_io.records import BaroSample


def test_datasheet_example_decodes_exactly():
    r = ms5611.compensate(ms5611.DATASHEET_C, ms5611.DATASHEET_D1, ms5611.DATASHEET_D2)
    assert r.temp_centi_c == 2007 and r.pressure_centi_mbar == 100009
    # the unrounded forms lie within one unit above the truncated integers
    assert 20.07 <= r.temp_c < 20.08 and 100009.0 <= r.pressure_pa < 100010.0


def test_an520_crc4_test_vector():
    assert ms5611.crc4([0x3132, 0x3334, 0x3536, 0x3738, 0x3940, 0x4142, 0x4344, 0x4500]) == 0xB
    assert ms5611.prom_crc_ok([0x3132, 0x3334, 0x3536, 0x3738, 0x3940, 0x4142, 0x4344, 0x450B])
    assert not ms5611.prom_crc_ok([0x3132, 0x3334, 0x3536, 0x3738, 0x3940, 0x4142, 0x4344, 0x4500])


def test_make_prom_has_valid_crc_for_any_serial():
    for serial in (0, 0x45, 0xFF):
        prom = ms5611.make_prom(serial=serial)
        assert ms5611.prom_crc_ok(prom) and prom[1:7] == ms5611.DATASHEET_C


def _tdiv(a, b):
    return a // b if a >= 0 else -((-a) // b)


@pytest.mark.parametrize("dt", [-600000, -1200000])  # about -0.3 C (first branch) and -20.5 C (both)
def test_second_order_terms_written_out(dt):
    c1, c2, c3, c4, c5, c6 = c = ms5611.DATASHEET_C
    d1, d2 = ms5611.DATASHEET_D1, c5 * 256 + dt
    temp = 2000 + _tdiv(dt * c6, 2**23)
    off = c2 * 2**16 + _tdiv(c4 * dt, 2**7)
    sens = c1 * 2**15 + _tdiv(c3 * dt, 2**8)
    assert temp < 2000
    t2, off2, sens2 = _tdiv(dt * dt, 2**31), _tdiv(5 * (temp - 2000) ** 2, 2), _tdiv(5 * (temp - 2000) ** 2, 4)
    if temp < -1500:
        off2 += 7 * (temp + 1500) ** 2
        sens2 += _tdiv(11 * (temp + 1500) ** 2, 2)
    p = _tdiv(_tdiv(d1 * (sens - sens2), 2**21) - (off - off2), 2**15)
    r = ms5611.compensate(c, d1, d2)
    assert (r.temp_centi_c, r.pressure_centi_mbar) == (temp - t2, p)
    assert ms5611.compensate(c, d1, d2, second_order=False).temp_centi_c == temp
    assert (temp < -1500) == (dt == -1200000)


def test_above_20c_second_order_changes_nothing():
    c = ms5611.DATASHEET_C
    assert ms5611.compensate(c, 9085466, 8600000) == ms5611.compensate(c, 9085466, 8600000, second_order=False)


def test_compensate_rejects_out_of_range():
    with pytest.raises(ParseError):
        ms5611.compensate(ms5611.DATASHEET_C, 1 << 24, 0)
    with pytest.raises(ParseError):
        ms5611.compensate((1, 2, 3), 0, 0)


@settings(max_examples=60, deadline=None)
@given(st.floats(30000.0, 110000.0), st.floats(-35.0, 80.0))
def test_raw_words_inverse_round_trips(p_pa, t_c):
    d1, d2 = ms5611.raw_words_for(ms5611.DATASHEET_C, p_pa, t_c)
    r = ms5611.compensate(ms5611.DATASHEET_C, d1, d2)
    assert r.temp_c == pytest.approx(t_c, abs=0.002)
    assert r.pressure_pa == pytest.approx(p_pa, abs=0.05)


def test_raw_words_of_a_repeated_reading_are_found_once(monkeypatch):
    calls = []
    compensate = ms5611.compensate
    monkeypatch.setattr(ms5611, "compensate", lambda *a, **k: calls.append(a) or compensate(*a, **k))
    first = ms5611.raw_words_for(ms5611.make_prom(), 100123.0, 23.45)
    n = len(calls)
    assert n > 20  # two bisections over 24-bit words
    assert ms5611.raw_words_for(list(ms5611.make_prom()), 100123, 23.45) == first  # PROM image, int pressure
    assert len(calls) == n


PROM = ms5611.make_prom()


def test_bridge_lines_byte_literals():
    line = encode_prom(PROM)
    assert line == b"$MSP,0000,9CBF,903C,5B15,5AF2,82B8,6E98,0000*" + line[-4:-2] + b"\r\n"
    # 9085466 = 0x8AA21A, 8569150 = 0x82C13E; 0x35 is the XOR of the characters between '$' and '*'
    assert functools.reduce(operator.xor, b"MSD,7,8AA21A,82C13E") == 0x35
    assert encode_raw(7, ms5611.DATASHEET_D1, ms5611.DATASHEET_D2) == b"$MSD,7,8AA21A,82C13E*35\r\n"
    p = Ms5611LineParser(location="base")
    prom, sample = p.feed(line + b"$MSD,7,8AA21A,82C13E*35\r\n", 11)
    assert isinstance(prom, Ms5611Prom) and prom.words == PROM
    assert isinstance(sample, BaroSample) and sample.location == "base" and sample.seq == 7 and sample.t_ns == 11
    assert int(sample.pressure_pa) == 100009 and sample.temp_c == pytest.approx(20.0799, abs=1e-4)


def test_raw_before_prom_and_bad_prom_and_bad_checksum():
    p = Ms5611LineParser()
    items = p.feed(b"$MSD,7,8AA21A,82C13E*35\r\n", 0)
    assert [x.kind for x in items] == ["no_prom"]
    bad = list(PROM)
    bad[3] ^= 1
    items = p.feed(encode_prom(bad), 0)
    assert [x.kind for x in items] == ["bad_prom"] and p.prom is None
    items = p.feed(b"$MSD,7,8ABCDA,82C13E*7B\r\n", 0)
    assert [x.kind for x in items] == ["bad_checksum"] and p.stats.bad_checksum == 1


def test_line_split_and_garbage_before_dollar():
    data = b"\x00\xff$MS" + encode_prom(PROM) + encode_raw(1, 9085466, 8569150)
    p = Ms5611LineParser()
    out = []
    for k in range(0, len(data), 3):
        out += p.feed(data[k:k + 3], k)
    recs = [x for x in out if not isinstance(x, ParseErrorEvent)]
    assert [type(x).__name__ for x in recs] == ["Ms5611Prom", "BaroSample"]


def test_encode_sample_is_the_inverse_of_the_line_parser():
    prom = ms5611.make_prom()
    sample = BaroSample(t_ns=0, location="base", pressure_pa=99_876.5, temp_c=12.25, seq=7)
    p = Ms5611LineParser(location="base")
    (got,) = p.feed(encode_prom(prom) + encode_sample(sample, prom), 3)[1:]
    assert isinstance(got, BaroSample) and (got.t_ns, got.location, got.seq) == (3, "base", 7)
    assert got.pressure_pa == pytest.approx(99_876.5, abs=0.05) and got.temp_c == pytest.approx(12.25, abs=0.01)
