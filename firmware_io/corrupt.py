"""Seeded corruption of byte streams for simulated devices and tests: flipped bits, dropped bytes,
split and merged reads. Every function takes the generator explicitly (`random.Random` or a numpy
`Generator`), so a seed reproduces the same damage; none reads a clock or global randomness.

Functions that damage bytes also return the indices (into the input) of the bytes they touched, so a
test can tell which frames came through intact.
"""
from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Any, Sequence


class _Rng:
    """The two draws we need, from either generator kind."""

    def __init__(self, rng: Any) -> None:
        self._r = rng
        self._np = not isinstance(rng, random.Random) and hasattr(rng, "integers")

    def random(self) -> float:
        return float(self._r.random())

    def randrange(self, a: int, b: int) -> int:
        """Uniform integer in [a, b)."""
        return int(self._r.integers(a, b)) if self._np else self._r.randrange(a, b)

    def sample(self, n: int, k: int) -> list[int]:
        if self._np:
            return [int(x) for x in self._r.choice(n, size=k, replace=False)]
        return self._r.sample(range(n), k)


def flip_bits(data: bytes, rng: Any, p_byte: float) -> tuple[bytes, set[int]]:
    """Each byte independently, with probability `p_byte`, XORed with a random non-zero mask (one or
    more flipped bits). Returns the new bytes and the indices changed."""
    r = _Rng(rng)
    out = bytearray(data)
    touched: set[int] = set()
    for i in range(len(out)):
        if r.random() < p_byte:
            out[i] ^= r.randrange(1, 256)
            touched.add(i)
    return bytes(out), touched


def corrupt_fraction(data: bytes, rng: Any, fraction: float) -> tuple[bytes, set[int]]:
    """Exactly `int(len(data) * fraction)` distinct bytes replaced by a different value (the contract
    check's model of 1 % corruption)."""
    r = _Rng(rng)
    out = bytearray(data)
    idx = r.sample(len(out), int(len(out) * fraction))
    for i in idx:
        out[i] = (out[i] + r.randrange(1, 256)) % 256
    return bytes(out), set(idx)


def drop_bytes(data: bytes, rng: Any, p_byte: float) -> tuple[bytes, set[int]]:
    """Each byte independently lost with probability `p_byte` (a UART overrun). Returns the surviving
    bytes and the indices (into `data`) that were dropped."""
    r = _Rng(rng)
    keep = bytearray()
    dropped: set[int] = set()
    for i, b in enumerate(data):
        if r.random() < p_byte:
            dropped.add(i)
        else:
            keep.append(b)
    return bytes(keep), dropped


def split_reads(data: bytes, rng: Any, max_len: int = 64) -> list[bytes]:
    """Cut `data` into reads of 1..max_len bytes, as a serial driver delivers them."""
    r = _Rng(rng)
    out: list[bytes] = []
    i = 0
    while i < len(data):
        n = r.randrange(1, max_len + 1)
        out.append(data[i:i + n])
        i += n
    return out


def merge_reads(chunks: Sequence[bytes], rng: Any, p_merge: float = 0.5) -> list[bytes]:
    """Join neighbouring reads with probability `p_merge` each (a late reader gets two frames at once)."""
    r = _Rng(rng)
    out: list[bytes] = []
    for c in chunks:
        if out and r.random() < p_merge:
            out[-1] = out[-1] + c
        else:
            out.append(bytes(c))
    return out


@dataclass(frozen=True)
class CorruptionParams:
    """How a simulated link damages a stream: per-byte bit-flip and drop probabilities, reads of up to
    `max_read` bytes, neighbouring reads merged with `merge_prob`. All zero/one-read = a perfect link."""

    flip_prob: float = 0.0
    drop_prob: float = 0.0
    max_read: int = 64
    merge_prob: float = 0.0


def corrupt_stream(data: bytes, rng: Any, params: CorruptionParams) -> tuple[list[bytes], set[int]]:
    """Apply `params` to `data`: flips, then drops, then read splitting and merging. Returns the reads
    and the indices of `data` that were flipped or dropped."""
    flipped, touched = flip_bits(data, rng, params.flip_prob) if params.flip_prob > 0 else (data, set())
    if params.drop_prob > 0:
        # drop indices refer to the flipped stream, which is index-aligned with `data`
        flipped, dropped = drop_bytes(flipped, rng, params.drop_prob)
        touched |= dropped
    reads = split_reads(flipped, rng, params.max_read)
    if params.merge_prob > 0:
        reads = merge_reads(reads, rng, params.merge_prob)
    return reads, touched
