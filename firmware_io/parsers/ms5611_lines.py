"""MS5611 bridge line protocol: how a microcontroller forwards one MS5611's raw words over a UART.

The MS5611 itself speaks I2C/SPI, so a serial stream of it is always a bridge's invention; this is
ours, NMEA-like so it is readable in a terminal and self-synchronising on '$':

    $MSP,<w0>,<w1>,<w2>,<w3>,<w4>,<w5>,<w6>,<w7>*CS\\r\\n   PROM: 8 words, 4 hex digits each
    $MSD,<seq>,<D1>,<D2>*CS\\r\\n                            one conversion pair: seq decimal 0..65535,
                                                          D1 and D2 as 6 hex digits (24-bit words)

CS = XOR of every character between '$' and '*', two upper-case hex digits. The bridge sends the PROM at
start-up and then every few seconds, so a capture that starts midway becomes decodable after one PROM.
A PROM whose CRC4 fails is rejected (`bad_prom`) and the previous good one stays in use. `$MSD` lines
before any good PROM are reported as `no_prom` (they cannot be compensated).

Records: `Ms5611Prom` for an accepted PROM, `BaroSample` (pressure in Pa and temperature in deg C from
`ms5611.compensate`, the unrounded forms) for each `$MSD` line.
"""
from __future__ import annotations

from dataclasses import dataclass

from firmware_io.errors import BAD_CHECKSUM, BAD_FRAME, BAD_PROM, NO_PROM
from firmware_io.parsers import ms5611
from firmware_io.parsers.base import Reject
from firmware_io.parsers.lines import LineParser
from firmware_io.records import BaroSample

PROTOCOL = "ms5611"
SEQ_MODULUS = 1 << 16  # the bridge's conversion counter wraps here


@dataclass(frozen=True)
class Ms5611Prom:
    """An accepted PROM image (8 words, CRC4 checked) and when it arrived."""

    t_ns: int
    words: tuple[int, ...]

    def as_dict(self) -> dict[str, object]:
        return {"record": "Ms5611Prom", "t_ns": self.t_ns, "words": list(self.words),
                "c": list(self.words[1:7]), "crc4": self.words[7] & 0xF}


def nmea_checksum(body: bytes) -> int:
    cs = 0
    for b in body:
        cs ^= b
    return cs


def _wrap(body: str) -> bytes:
    b = body.encode()
    return b"$" + b + b"*%02X\r\n" % nmea_checksum(b)


def encode_prom(prom: tuple[int, ...] | list[int]) -> bytes:
    """The `$MSP` line for an 8-word PROM image."""
    return _wrap("MSP," + ",".join(f"{w & 0xFFFF:04X}" for w in prom))


def encode_raw(seq: int, d1: int, d2: int) -> bytes:
    """The `$MSD` line for one conversion pair."""
    return _wrap(f"MSD,{seq % SEQ_MODULUS},{d1 & 0xFFFFFF:06X},{d2 & 0xFFFFFF:06X}")


def encode_sample(sample: BaroSample, prom: tuple[int, ...], seq: int | None = None) -> bytes:
    """The `$MSD` line a bridge would send for `sample` (pressure_pa, temp_c; 20 C if absent)."""
    d1, d2 = ms5611.raw_words_for(prom, sample.pressure_pa, 20.0 if sample.temp_c is None else sample.temp_c)
    return encode_raw(sample.seq if seq is None else seq, d1, d2)  # type: ignore[arg-type]


def _hex(field: bytes, digits: int) -> int:
    if len(field) != digits or not all(c in b"0123456789ABCDEFabcdef" for c in field):
        raise Reject(BAD_FRAME, f"expected {digits} hex digits, got {field[:16]!r}")
    return int(field, 16)


class Ms5611LineParser(LineParser):
    """Incremental parser of the bridge lines. `location` ("tag" or "base") goes into every sample."""

    protocol = PROTOCOL
    max_line = 128

    def __init__(self, location: str = "tag", source: str = "baro") -> None:
        super().__init__()
        self.location = location
        self.source = source
        self.prom: tuple[int, ...] | None = None

    def parse_line(self, line: bytes, t_ns: int) -> list[object]:
        dollar = line.rfind(b"$")
        if dollar < 0:
            raise Reject(BAD_FRAME, "no '$'")
        line = line[dollar:]  # garbage before the last '$' is the tail of a broken line
        star = line.find(b"*")
        if star < 0 or len(line) != star + 3:
            raise Reject(BAD_FRAME, "no '*CS' at the end")
        body = line[1:star]
        try:
            cs = int(line[star + 1:], 16)
        except ValueError:
            raise Reject(BAD_FRAME, "checksum is not hex") from None
        if nmea_checksum(body) != cs:
            raise Reject(BAD_CHECKSUM, f"checksum {cs:02X} != {nmea_checksum(body):02X}")
        fields = body.split(b",")
        if fields[0] == b"MSP" and len(fields) == 9:
            words = tuple(_hex(f, 4) for f in fields[1:])
            if not ms5611.prom_crc_ok(words):
                raise Reject(BAD_PROM, "PROM CRC4 mismatch")
            self.prom = words
            return [Ms5611Prom(t_ns, words)]
        if fields[0] == b"MSD" and len(fields) == 4:
            if not fields[1].isdigit() or len(fields[1]) > 5:
                raise Reject(BAD_FRAME, "bad sequence number")
            seq = int(fields[1])
            d1, d2 = _hex(fields[2], 6), _hex(fields[3], 6)
            if self.prom is None:
                raise Reject(NO_PROM, "raw words before any valid PROM")
            r = ms5611.compensate(self.prom, d1, d2)
            return [BaroSample(t_ns=t_ns, location=self.location, pressure_pa=r.pressure_pa,  # type: ignore[arg-type]
                               temp_c=r.temp_c, seq=seq, source=self.source)]
        raise Reject(BAD_FRAME, f"unknown sentence {fields[0][:8]!r} with {len(fields)} fields")
