"""DWM1001 `lec` and TREK1000 `mc` line parsers: byte literals, malformed lines, encoders."""
from __future__ import annotations

import pytest

from firmware_io.errors import ParseError, ParseErrorEvent
from firmware_io.parsers import dwm1001, trek1000
from firmware_io.records import RangeFrame

LEC = (b"DIST,4,AN0,1151,0.00,0.00,0.00,3.26,AN1,0CA8,5.00,0.00,0.00,2.10,AN2,111C,5.00,5.00,0.00,4.07,"
       b"AN3,1150,0.00,5.00,0.00,0.55,POS,1.22,1.10,0.74,53\r\n")


def test_lec_byte_literal():
    p = dwm1001.LecParser(anchor_map={"1151": "A"})
    (f,) = p.feed(b"dwm> lec\r\n" + LEC, 5)[1:]
    assert isinstance(f, RangeFrame) and f.t_ns == 5 and f.seq is None
    assert dict(f.ranges_m) == {"A": 3.26, "0CA8": 2.10, "111C": 4.07, "1150": 0.55}
    assert p.stats.frames == 1


def test_lec_without_pos_and_malformed():
    f = dwm1001.decode_line("DIST,1,AN0,1151,0.00,0.00,0.00,3.26")
    assert dict(f.ranges_m) == {"1151": 3.26}
    for bad in ("DIST,2,AN0,1151,0.00,0.00,0.00,3.26", "DIST,1,AN0,1151,0.00,0.00,0.00,3.2x",
                "DIST,1,AN1,1151,0.00,0.00,0.00,3.26", "DIST,1,AN0,ZZZZ,0.00,0.00,0.00,3.26",
                "DIST,1,AN0,1151,0.00,0.00,0.00,nan", "POS,1,2,3,4"):
        with pytest.raises(ParseError):
            dwm1001.decode_line(bad)


def test_lec_encoder_round_trip():
    fr = RangeFrame(t_ns=0, ranges_m={"1151": 3.256, "0CA8": 12.0})
    line = dwm1001.encode_lec(fr, pos_m=(1.0, 2.0, 0.5))
    assert line == b"DIST,2,AN0,1151,0.00,0.00,0.00,3.26,AN1,0CA8,0.00,0.00,0.00,12.00,POS,1.00,2.00,0.50,50\r\n"
    assert dict(dwm1001.decode_line(line).ranges_m) == {"1151": 3.26, "0CA8": 12.0}


MC = b"mc 07 000004ec 000008ee 0000087e 00000000 6cc0 0a 00a0642b a0:0\r\n"


def test_trek1000_mc_byte_literal_and_other_kinds():
    p = trek1000.Trek1000Parser()
    items = p.feed(b"mr 07 0000041a 00000830 000007c0 00000000 6cc0 0a 40414041 a0:0\r\n"
                   b"ma 0e 00000000 000006cb 000006a5 00000282 6cc3 52 00a06482 a0:0\r\n" + MC, 3)
    frames = [x for x in items if isinstance(x, RangeFrame)]
    assert len(frames) == 1
    (f,) = frames
    assert dict(f.ranges_m) == {"0": 1.26, "1": 2.286, "2": 2.174} and f.seq == 0x0A and f.t_ns == 3
    assert p.stats.frames == 1 and p.stats.bad_frame == 0


def test_trek1000_negative_range_and_malformed():
    f = trek1000.decode_line("mc 01 fffffff6 00000000 00000000 00000000 0001 ff 00000000 a1:0")
    assert dict(f.ranges_m) == {"0": -0.01} and f.seq == 255
    for bad in ("mc 07 000004ec 000008ee 0000087e 6cc0 0a 00a0642b a0:0", "mc 1f " + "00000000 " * 4 + "0000 00 00000000 a0:0",
                "mc 07 000004eg 000008ee 0000087e 00000000 6cc0 0a 00a0642b a0:0"):
        with pytest.raises(ParseError):
            trek1000.decode_line(bad)
    assert trek1000.decode_line(MC.replace(b"mc", b"ma")) is None


def test_trek1000_encoder_round_trip():
    fr = RangeFrame(t_ns=0, ranges_m={"0": 1.26, "2": 2.174, "3": 0.5}, seq=0x10A)
    line = trek1000.encode_mc(fr, nranges=0x6CC0)
    assert line == b"mc 0d 000004ec 00000000 0000087e 000001f4 6cc0 0a 00000000 a0:0\r\n"
    out = trek1000.decode_line(line)
    assert dict(out.ranges_m) == dict(fr.ranges_m) and out.seq == 0x0A


def test_line_parsers_cap_long_garbage():
    for p in (dwm1001.LecParser(), trek1000.Trek1000Parser()):
        p.feed(b"x" * 5000, 0)
        assert len(p._buf) <= p.max_line
        items = p.feed(b"yyy\n" + (LEC if isinstance(p, dwm1001.LecParser) else MC), 0)
        assert sum(isinstance(x, RangeFrame) for x in items) == 1
        assert all(isinstance(x, (RangeFrame, ParseErrorEvent)) for x in items)
