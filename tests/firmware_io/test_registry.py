"""The protocol registry: parsers by name, and the facts each protocol's registry entry states about
its records (which watchdog streams they feed, where their sequence numbers wrap), checked against the
table the runtime used before these facts moved here and against the protocols' own encoders and parsers."""
from __future__ import annotations

import re

import pytest

from firmware_io.config import ConfigError, DeviceConfig
from firmware_io.errors import ParseError
from firmware_io.parsers import dwm1001, jy901, ms5611, ms5611_lines, nlink, registry, tag_frame, trek1000
from firmware_io.parsers.registry import PROTOCOLS, make_parser, make_stream, sequence_modulus, streams_carried
from firmware_io.records import BaroSample, ImuSample, RangeFrame

# The table hrc_localizer/runtime/stages.py held (ms5611 -> baro_<location or tag>), and its modulus rule:
# the TREK1000 range counter wraps at 256, every other counter at 65536.
RUNTIME_STREAMS = {"tag": ("uwb", "imu", "baro_tag"), "base": ("baro_base",), "nlink": ("uwb",),
                   "dwm1001-lec": ("uwb",), "trek1000": ("uwb",), "jy901": ("imu",)}


def test_streams_carried_reproduce_the_runtime_table_for_every_protocol():
    for protocol in PROTOCOLS:
        if protocol == "ms5611":
            assert streams_carried(protocol) == ("baro_tag",)
            assert streams_carried(protocol, "tag") == ("baro_tag",)
            assert streams_carried(protocol, "base") == ("baro_base",)
        else:
            for location in (None, "tag", "base"):  # a location only matters to a bare barometer
                assert streams_carried(protocol, location) == RUNTIME_STREAMS[protocol], protocol
    assert set(RUNTIME_STREAMS) | {"ms5611"} == set(PROTOCOLS)


def test_sequence_modulus_reproduces_the_runtime_rule():
    moduli = {p: sequence_modulus(p) for p in PROTOCOLS}
    assert moduli == {"jy901": None, "ms5611": 65536, "nlink": None, "dwm1001-lec": None, "trek1000": 256,
                      "tag": 65536, "base": 65536}
    # the runtime's rule gave 65536 to every stream but a TREK1000's uwb; where the registry says None the
    # records carry no sequence number, so no modulus applies to them
    for p, m in moduli.items():
        assert m in (None, 256 if p == "trek1000" else 65536)


def _seqs(records):
    return [getattr(r, "seq", None) for r in records if isinstance(r, (RangeFrame, BaroSample, ImuSample))]


def test_sequence_moduli_are_what_the_codecs_do():
    fr = RangeFrame(t_ns=0, ranges_m={"0": 1.0, "1": 2.0})
    baro = BaroSample(t_ns=0, location="tag", pressure_pa=100_000.0, temp_c=20.0)
    imu = ImuSample(t_ns=0, acc_mps2=(0.0, 0.0, 9.8), quat_wxyz=(1.0, 0.0, 0.0, 0.0))
    m = sequence_modulus("tag")
    assert m == tag_frame.SEQ_MODULUS == sequence_modulus("base")
    enc = tag_frame.TagEncoder(seq0=m - 1)
    p = make_stream("tag")
    got = _seqs(p.feed(enc.encode(0, fr, baro, imu) + enc.encode(1, fr, baro, imu), 0))
    assert got == [m - 1] * 3 + [0] * 3  # every stream of the frame numbered by its one counter
    base = tag_frame.BaseEncoder(seq0=m - 1)
    assert _seqs(make_stream("base").feed(base.encode(0, baro=baro) + base.encode(1, baro=baro), 0)) == [m - 1, 0]
    m = sequence_modulus("ms5611")
    assert m == ms5611_lines.SEQ_MODULUS
    prom = ms5611.make_prom()
    line = ms5611_lines.encode_prom(prom) + ms5611_lines.encode_raw(m - 1, 9085466, 8569150) + \
        ms5611_lines.encode_raw(m, 9085466, 8569150)
    assert _seqs(make_stream("ms5611").feed(line, 0)) == [m - 1, 0]
    m = sequence_modulus("trek1000")
    assert m == trek1000.SEQ_MODULUS
    lines = trek1000.encode_mc(RangeFrame(t_ns=0, ranges_m={"0": 1.0}, seq=m - 1)) + \
        trek1000.encode_mc(RangeFrame(t_ns=0, ranges_m={"0": 1.0}, seq=m))
    assert _seqs(make_stream("trek1000").feed(lines, 0)) == [m - 1, 0]
    # protocols without a counter: their records carry no sequence number
    assert sequence_modulus("nlink") is None and _seqs(make_stream("nlink").feed(nlink.encode_node_frame2(fr), 0)) == [None]
    assert sequence_modulus("dwm1001-lec") is None
    assert _seqs(make_stream("dwm1001-lec").feed(dwm1001.encode_lec(RangeFrame(t_ns=0, ranges_m={"1151": 2.0})), 0)) == [None]
    assert sequence_modulus("jy901") is None and _seqs(make_stream("jy901").feed(jy901.encode_imu_sample(imu), 0)) == [None]


def test_device_config_streams_and_modulus():
    def dev(protocol, location=None):
        return DeviceConfig(name="d", port="loop://", baud=115200, protocol=protocol, location=location)
    assert dev("tag").streams == ("uwb", "imu", "baro_tag") and dev("tag").sequence_modulus == 65536
    assert dev("ms5611", "base").streams == ("baro_base",) and dev("ms5611").streams == ("baro_tag",)
    assert dev("trek1000").sequence_modulus == 256 and dev("nlink").sequence_modulus is None


def test_stream_kwargs_for_every_protocol():
    amap = {"0": "A"}

    def dev(protocol):  # each protocol with the keys that apply to it
        carried = registry.spec(protocol).streams
        return DeviceConfig(name="d", port="x", baud=9600, protocol=protocol, anchor_map=amap if "uwb" in carried else {},
                            location="base" if any(registry.LOCATION in s for s in carried) else None)
    got = {p: dev(p).stream_kwargs() for p in PROTOCOLS}
    assert got == {"jy901": {}, "ms5611": {"location": "base"}, "nlink": {"anchor_map": amap},
                   "dwm1001-lec": {"anchor_map": amap}, "trek1000": {"anchor_map": amap}, "tag": {"anchor_map": amap},
                   "base": {}}
    assert DeviceConfig(name="d", port="x", baud=9600, protocol="ms5611").stream_kwargs() == {"location": "tag"}


def test_every_entry_builds_its_parsers_and_unknown_names_fail_clearly():
    for protocol in PROTOCOLS:
        entry = registry.spec(protocol)
        frame_level, record_level = make_parser(protocol), make_stream(protocol)
        assert type(frame_level).__name__ == entry.frame_parser and type(record_level).__name__ == entry.stream_parser
        assert frame_level.feed(b"", 0) == [] and registry.describe(protocol) == entry.description
    for call in (make_parser, make_stream, sequence_modulus, streams_carried, registry.describe):
        with pytest.raises(ParseError, match="unknown protocol 'nmea'; known: jy901"):
            call("nmea")


@pytest.mark.parametrize("key, value, says", [
    ("anchor_map", "abc", "anchor_map must be a table"),
    ("anchor_map", {"0": 3}, "anchor_map values must be cell anchor ids"),
    ("read_timeout_s", "a", "read_timeout_s must be a number of seconds > 0"),
    ("read_timeout_s", 0.0, "read_timeout_s must be a number of seconds > 0"),
    ("reconnect_s", -1.0, "reconnect_s must be a number of seconds >= 0"),
    ("latency_s", True, "latency_s must be a number of seconds >= 0"),
    ("latency_s", 2.0, "latency_s must be a number of seconds in [0, 1.0]"),
    ("read_size", 1.5, "read_size must be a positive integer"),
    ("read_size", "4096", "read_size must be a positive integer"),
])
def test_a_device_key_of_the_wrong_type_or_range_is_one_clear_error(key, value, says):
    with pytest.raises(ConfigError, match="^device 'd': " + re.escape(says)):
        DeviceConfig(name="d", port="x", baud=9600, protocol="nlink", **{key: value})


def test_keys_that_do_not_apply_to_the_protocol_are_refused():
    with pytest.raises(ConfigError, match="location applies only to a bare barometer"):
        DeviceConfig(name="d", port="x", baud=9600, protocol="nlink", location="tag")
    with pytest.raises(ConfigError, match="anchor_map applies only to a device carrying UWB ranges"):
        DeviceConfig(name="d", port="x", baud=9600, protocol="jy901", anchor_map={"0": "A"})
    assert DeviceConfig(name="d", port="x", baud=9600, protocol="ms5611", location="base").location == "base"
