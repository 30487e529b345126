"""Target: 10^5 random and mutated byte strings per protocol never make a parser raise anything but
`ParseError`; the stream parsers do not raise at all (bad bytes come back as ParseErrorEvents), every
item they return is a record or a ParseErrorEvent, and their buffers stay bounded."""
from __future__ import annotations

import random
import zlib

import pytest

from firmware_io.capture import CaptureRecord, decode_record
from firmware_io.errors import ParseError, ParseErrorEvent
from firmware_io.parsers import PROTOCOLS, dwm1001, jy901, make_parser, nlink, trek1000
from firmware_io.parsers.jy901 import Jy901Frame
from firmware_io.parsers.ms5611 import make_prom
from firmware_io.parsers.ms5611_lines import Ms5611Prom, encode_prom, encode_raw
from firmware_io.parsers.tag_frame import BaseEncoder, TagEncoder, TagFrameHeader
from firmware_io.records import BaroSample, ImuSample, RangeFrame

N_STRINGS = 100_000
RECORD_TYPES = (Jy901Frame, Ms5611Prom, TagFrameHeader, RangeFrame, BaroSample, ImuSample, ParseErrorEvent)


def _seeds() -> dict[str, list[bytes]]:
    """Valid frames of each protocol: the raw material the mutations start from."""
    fr = RangeFrame(t_ns=0, ranges_m={"0": 1.5, "1": 2.0, "2": 3.25, "3": 0.75}, seq=3)
    imu = ImuSample(t_ns=0, acc_mps2=(0.1, 0.2, 9.8), gyro_radps=(0.1, 0.0, -0.1), quat_wxyz=(1.0, 0.0, 0.0, 0.0))
    baro = BaroSample(t_ns=0, location="tag", pressure_pa=100000.0, temp_c=21.0)
    tag, base = TagEncoder(prom_every=2), BaseEncoder(prom_every=2)
    return {
        "jy901": [jy901.encode_imu_sample(imu, with_angle=True), jy901.encode_pressure(101000.0, 3.0)],
        "ms5611": [encode_prom(make_prom()), encode_raw(1, 9085466, 8569150)],
        "nlink": [nlink.encode_node_frame2(fr), nlink.encode_tag_frame0(fr)],
        "dwm1001-lec": [dwm1001.encode_lec(RangeFrame(t_ns=0, ranges_m={"1151": 2.0, "0CA8": 3.0}), pos_m=(1, 2, 3))],
        "trek1000": [trek1000.encode_mc(fr)],
        "tag": [tag.encode(0, fr, baro, imu), tag.encode(1, fr, baro, imu)],
        "base": [base.encode(0, baro=baro), base.encode(1, baro=baro)],
    }


def _mutate(rng: random.Random, s: bytes) -> bytes:
    b = bytearray(s)
    for _ in range(rng.randrange(1, 4)):
        op = rng.randrange(6)
        if op == 0 and b:                                  # flip bits
            b[rng.randrange(len(b))] ^= rng.randrange(1, 256)
        elif op == 1 and b:                                # delete a run
            i = rng.randrange(len(b))
            del b[i:i + rng.randrange(1, 8)]
        elif op == 2:                                      # insert random bytes
            i = rng.randrange(len(b) + 1)
            b[i:i] = rng.randbytes(rng.randrange(1, 8))
        elif op == 3 and b:                                # truncate
            del b[rng.randrange(len(b)):]
        elif op == 4 and b:                                # duplicate a slice
            i = rng.randrange(len(b))
            b[i:i] = b[i:i + rng.randrange(1, 16)]
        else:                                              # set extreme bytes (0x00/0xff/headers)
            if b:
                b[rng.randrange(len(b))] = rng.choice((0x00, 0xFF, 0x55, 0xA5, 0x5A, 0x24, 0x0A, 0x2C))
    return bytes(b)


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_random_and_mutated_strings_never_raise(protocol):
    rng = random.Random(zlib.crc32(protocol.encode()))  # str hash() is salted per process
    seeds = _seeds()[protocol]
    long_lived = make_parser(protocol)
    for k in range(N_STRINGS):
        if k % 2:
            s = rng.randbytes(rng.randrange(0, 48))
        else:
            s = _mutate(rng, rng.choice(seeds))
        items = long_lived.feed(s, k)
        if k % 16 == 0:
            items = items + make_parser(protocol).feed(s, k)
        for it in items:
            assert isinstance(it, RECORD_TYPES), type(it)
    # bounded memory whatever came in
    assert len(long_lived._buf) <= 4096
    # and the parser is still alive: a valid frame after all that garbage is decoded
    tail = long_lived.feed(b"\n" + seeds[0] + seeds[-1], N_STRINGS)
    assert any(not isinstance(it, ParseErrorEvent) for it in tail)


def test_single_frame_decoders_raise_only_parse_error():
    rng = random.Random(11)
    seeds = _seeds()
    decoders = [
        (jy901.decode_frame, seeds["jy901"][0][:11]),
        (nlink.decode_frame, seeds["nlink"][0]),
        (dwm1001.decode_line, seeds["dwm1001-lec"][0]),
        (trek1000.decode_line, seeds["trek1000"][0]),
        (decode_record, CaptureRecord(1, "tag", 2, b"abc").encode()),
    ]
    for fn, seed in decoders:
        for k in range(4000):
            s = _mutate(rng, seed) if k % 2 else rng.randbytes(rng.randrange(0, 40))
            try:
                fn(s)
            except ParseError:
                pass
