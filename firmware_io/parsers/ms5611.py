"""MS5611-01BA03 barometer arithmetic: PROM CRC4, first- and second-order compensation, and its inverse.

Pure integer functions (no I/O). Conventions of the datasheet (MEAS MS5611-01BA03, "Pressure and
temperature calculation"; PROM CRC from application note AN520):

    dT   = D2 - C5 * 2^8
    TEMP = 2000 + dT * C6 / 2^23                      (0.01 deg C)
    OFF  = C2 * 2^16 + C4 * dT / 2^7
    SENS = C1 * 2^15 + C3 * dT / 2^8
    P    = (D1 * SENS / 2^21 - OFF) / 2^15            (0.01 mbar = 1 Pa)

    second order, TEMP < 20 C:   T2 = dT^2 / 2^31, OFF2 = 5 (TEMP-2000)^2 / 2, SENS2 = 5 (TEMP-2000)^2 / 4
                  TEMP < -15 C:  OFF2 += 7 (TEMP+1500)^2, SENS2 += 11 (TEMP+1500)^2 / 2
    TEMP -= T2, OFF -= OFF2, SENS -= SENS2

Divisions truncate toward zero as the datasheet's C reference does with int64 operands.
`compensate()` returns the datasheet integers and, alongside, the same formula evaluated without the
last two integer divisions (`pressure_pa`, `temp_c` as floats): the raw D1 word resolves about 0.02 Pa,
the integer result only 1 Pa (about 8 cm of height), and the height branch wants the finer value.
Both are exact functions of (PROM, D1, D2), so replay from raw words reproduces them bit for bit.
"""
from __future__ import annotations

import functools

from dataclasses import dataclass

from firmware_io.errors import ParseError

# The datasheet's worked example (docs/facts.md): C1..C6, D1, D2 -> TEMP 2007, P 100009.
DATASHEET_C = (40127, 36924, 23317, 23282, 33464, 28312)
DATASHEET_D1 = 9085466
DATASHEET_D2 = 8569150

MAX_ADC = (1 << 24) - 1


def _tdiv(a: int, b: int) -> int:
    """Integer division truncating toward zero (C semantics); b > 0."""
    return a // b if a >= 0 else -((-a) // b)


def crc4(prom: tuple[int, ...] | list[int]) -> int:
    """AN520 CRC4 of the 8 PROM words (the low byte of word 7, which holds the CRC, is zeroed first)."""
    if len(prom) != 8:
        raise ParseError(f"ms5611: PROM has 8 words, got {len(prom)}")
    words = [w & 0xFFFF for w in prom]
    words[7] &= 0xFF00
    rem = 0
    for cnt in range(16):
        rem ^= (words[cnt >> 1] & 0x00FF) if cnt & 1 else (words[cnt >> 1] >> 8)
        for _ in range(8):
            rem = ((rem << 1) ^ 0x3000) if rem & 0x8000 else (rem << 1)
            rem &= 0xFFFF
    return (rem >> 12) & 0xF


def prom_crc_ok(prom: tuple[int, ...] | list[int]) -> bool:
    """True when the CRC stored in the low nibble of word 7 matches `crc4(prom)`."""
    return len(prom) == 8 and crc4(prom) == (prom[7] & 0xF)


def make_prom(c: tuple[int, int, int, int, int, int] = DATASHEET_C, factory: int = 0, serial: int = 0) -> tuple[int, ...]:
    """An 8-word PROM image from C1..C6 with a correct CRC4 (for simulated barometers)."""
    words = [factory & 0xFFFF, *c, (serial & 0xFF) << 8]
    words[7] |= crc4(words)
    return tuple(words)


@dataclass(frozen=True)
class Ms5611Reading:
    """Compensated result. `temp_centi_c` and `pressure_centi_mbar` are the datasheet integers
    (0.01 deg C, 0.01 mbar = 1 Pa); `temp_c` and `pressure_pa` the same formula without the final
    integer truncations (deg C, Pa)."""

    temp_centi_c: int
    pressure_centi_mbar: int
    temp_c: float
    pressure_pa: float


def compensate(c: tuple[int, ...] | list[int], d1: int, d2: int, second_order: bool = True) -> Ms5611Reading:
    """Datasheet compensation of raw words `d1` (pressure) and `d2` (temperature) with coefficients
    `c` = C1..C6 (a 6-tuple) or a whole 8-word PROM image. Raises `ParseError` for out-of-range input."""
    if len(c) == 8:
        c = c[1:7]
    if len(c) != 6:
        raise ParseError(f"ms5611: need C1..C6, got {len(c)} values")
    if not (0 <= d1 <= MAX_ADC and 0 <= d2 <= MAX_ADC):
        raise ParseError(f"ms5611: ADC words are 24-bit, got D1={d1} D2={d2}")
    c1, c2, c3, c4, c5, c6 = c
    dt = d2 - c5 * 256
    temp_num = dt * c6                       # TEMP = 2000 + temp_num / 2^23
    temp = 2000 + _tdiv(temp_num, 1 << 23)
    off = c2 * 65536 + _tdiv(c4 * dt, 128)
    sens = c1 * 32768 + _tdiv(c3 * dt, 256)
    t2 = 0
    t2_f = 0.0
    if second_order and temp < 2000:
        t2_f = dt * dt / float(1 << 31)
        t2 = _tdiv(dt * dt, 1 << 31)
        off2 = _tdiv(5 * (temp - 2000) ** 2, 2)
        sens2 = _tdiv(5 * (temp - 2000) ** 2, 4)
        if temp < -1500:
            off2 += 7 * (temp + 1500) ** 2
            sens2 += _tdiv(11 * (temp + 1500) ** 2, 2)
        temp -= t2
        off -= off2
        sens -= sens2
    p_num = _tdiv(d1 * sens, 1 << 21) - off  # P = p_num / 2^15
    p = _tdiv(p_num, 1 << 15)
    # the float forms keep the fractions the integer path truncates in its last step
    temp_f = (2000.0 + temp_num / float(1 << 23) - t2_f) / 100.0
    p_f = (d1 * sens / float(1 << 21) - off) / float(1 << 15)
    return Ms5611Reading(temp, p, temp_f, p_f)


def _bisect(f, target: float, lo: int = 0, hi: int = MAX_ADC) -> int:
    """Smallest integer x in [lo, hi] with f(x) >= target for non-decreasing f, then the nearer of x-1, x."""
    a, b = lo, hi
    while a < b:
        m = (a + b) // 2
        if f(m) < target:
            a = m + 1
        else:
            b = m
    if a > lo and abs(f(a - 1) - target) <= abs(f(a) - target):
        return a - 1
    return a


def raw_words_for(c: tuple[int, ...] | list[int], pressure_pa: float, temp_c: float) -> tuple[int, int]:
    """The (D1, D2) a sensor with coefficients `c` would report at `pressure_pa`, `temp_c` -- the inverse
    of `compensate` used by simulated barometers. D2 is chosen first so that `temp_c` comes back to
    within one LSB of D2; then D1 so that `pressure_pa` comes back within one LSB of D1 (~0.02 Pa).
    Both outputs are monotonic in their word, which makes bisection exact."""
    if len(c) == 8:
        c = c[1:7]
    return _raw_words(tuple(c), float(pressure_pa), float(temp_c))


# simulated barometers report a few dozen distinct (pressure, temperature) pairs per run (whole pascals,
# hundredths of a degree): each pair's words are found once (26 compensations each)
@functools.lru_cache(maxsize=4096)
def _raw_words(c: tuple[int, ...], pressure_pa: float, temp_c: float) -> tuple[int, int]:
    d2 = _bisect(lambda x: compensate(c, 0, x).temp_c, temp_c)
    d1 = _bisect(lambda x: compensate(c, x, d2).pressure_pa, pressure_pa)
    return d1, d2
