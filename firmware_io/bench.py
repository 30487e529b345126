"""Parsing benchmarks (not tests: timing never decides a test). Called by `hrc-localizer bench`.

`bench_stages(n)` times single parser calls; `throughput()` measures sustained bytes/s per protocol and
compares with the parsing target: parsing must sustain at least 10x the devices' combined byte
rate with every port saturated at 921600 baud (8N1: 92 160 bytes/s per port). This module reads the
wall clock (`time.perf_counter_ns`); it is a benchmark, not part of any parsing path.

    python -m firmware_io.bench            # prints both as JSON
"""
from __future__ import annotations

import json
import time
from typing import Callable, Iterable

from firmware_io.config import DeviceConfig
from firmware_io.parsers import dwm1001, jy901, make_stream, nlink, trek1000
from firmware_io.parsers.ms5611 import make_prom
from firmware_io.parsers.ms5611_lines import encode_prom, encode_raw
from firmware_io.parsers.tag_frame import BaseEncoder, TagEncoder
from firmware_io.records import BaroSample, ImuSample, RangeFrame

TARGET_FACTOR = 10.0
DEFAULT_DEVICES = (
    DeviceConfig(name="tag", port="/dev/ttyUSB0", baud=921600, protocol="tag"),
    DeviceConfig(name="base", port="/dev/ttyUSB1", baud=921600, protocol="base"),
)


def _epoch_bytes(i: int) -> dict[str, bytes]:
    """One 20 Hz epoch of every protocol, as the devices would send it."""
    fr = RangeFrame(t_ns=0, ranges_m={str(k): 1.0 + k + i * 1e-3 for k in range(4)}, rssi_dbm={"0": -80.0}, seq=i & 0xFF)
    imu = ImuSample(t_ns=0, acc_mps2=(0.1, 0.2, 9.8), gyro_radps=(0.01, 0.02, 0.03), quat_wxyz=(1.0, 0.0, 0.0, 0.0))
    baro = BaroSample(t_ns=0, location="tag", pressure_pa=100000.0 + i * 0.1, temp_c=22.0)
    return {"fr": fr, "imu": imu, "baro": baro}  # type: ignore[dict-item]


def _streams(n: int) -> dict[str, list[bytes]]:
    """n frames (one per epoch) per protocol, pre-encoded so only parsing is timed."""
    tag, base = TagEncoder(prom_every=20), BaseEncoder(prom_every=20)
    prom_line = encode_prom(make_prom())
    out: dict[str, list[bytes]] = {p: [] for p in ("tag", "base", "jy901", "nlink", "ms5611", "dwm1001-lec", "trek1000")}
    for i in range(n):
        e = _epoch_bytes(i)
        fr, imu, baro = e["fr"], e["imu"], e["baro"]
        out["tag"].append(tag.encode(i * 50_000, fr, baro, imu))  # type: ignore[arg-type]
        out["base"].append(base.encode(i * 50_000, baro=baro))  # type: ignore[arg-type]
        out["jy901"].append(jy901.encode_imu_sample(imu))  # type: ignore[arg-type]
        out["nlink"].append(nlink.encode_node_frame2(fr))  # type: ignore[arg-type]
        out["ms5611"].append((prom_line if i % 20 == 0 else b"") + encode_raw(i, 9085466 + i, 8569150))
        out["dwm1001-lec"].append(dwm1001.encode_lec(fr))  # type: ignore[arg-type]
        out["trek1000"].append(trek1000.encode_mc(fr))  # type: ignore[arg-type]
    return out


def _time_calls(feed: Callable[[bytes, int], object], chunks: Iterable[bytes]) -> list[int]:
    clock = time.perf_counter_ns
    out = []
    for k, c in enumerate(chunks):
        t0 = clock()
        feed(c, k)
        out.append(clock() - t0)
    return out


def bench_stages(n: int = 2000) -> dict[str, list[int]]:
    """Per-call durations in ns. `parse`: one 20 Hz tick of the default cell's devices (one tag frame
    with 4 ranges + MS5611 + 3 JY901 frames, and one base frame) through their record-level parsers;
    `parse_<protocol>`: one epoch's frame of that protocol alone."""
    streams = _streams(n)
    tag, base = make_stream("tag"), make_stream("base")
    clock = time.perf_counter_ns
    stages: dict[str, list[int]] = {"parse": []}
    for k in range(n):
        t0 = clock()
        tag.feed(streams["tag"][k], k)
        base.feed(streams["base"][k], k)
        stages["parse"].append(clock() - t0)
    for proto, chunks in streams.items():
        stages["parse_" + proto.replace("-", "_")] = _time_calls(make_stream(proto).feed, chunks)
    return stages


def _bytes_per_s(proto: str, chunks: list[bytes], read_size: int = 4096, repeat: int = 3) -> float:
    """Best of `repeat` runs feeding the stream in `read_size` reads (the sustained case: full buffers)."""
    blob = b"".join(chunks)
    reads = [blob[i:i + read_size] for i in range(0, len(blob), read_size)]
    best = 0.0
    for _ in range(repeat):
        p = make_stream(proto)
        t0 = time.perf_counter_ns()
        for k, r in enumerate(reads):
            p.feed(r, k)
        dt = time.perf_counter_ns() - t0
        best = max(best, len(blob) / (dt / 1e9))
    return best


def throughput(devices: Iterable[DeviceConfig] = DEFAULT_DEVICES, n: int = 4000) -> dict[str, object]:
    """Measured parsing rate per protocol (bytes/s) against 10x the devices' combined line rate.

    `cpu_fraction_at_target` = sum over devices of 10 * line rate / measured rate: the share of one core
    that parsing all ports saturated at 10x their line rate would take; the target holds when <= 1.
    `measured_combined_bytes_per_s` is the rate of the devices' mix (weighted by their line rates)."""
    devices = list(devices)
    streams = _streams(n)
    measured = {p: _bytes_per_s(p, streams[p]) for p in sorted({d.protocol for d in devices})}
    line = sum(d.byte_rate_bps for d in devices)
    required = TARGET_FACTOR * line
    frac = sum(TARGET_FACTOR * d.byte_rate_bps / measured[d.protocol] for d in devices)
    combined = line / sum(d.byte_rate_bps / measured[d.protocol] for d in devices)
    return {
        "devices": {d.name: {"protocol": d.protocol, "baud": d.baud, "line_bytes_per_s": d.byte_rate_bps} for d in devices},
        "measured_bytes_per_s": measured,
        "measured_combined_bytes_per_s": combined,
        "required_bytes_per_s": required,
        "factor_vs_line_rate": combined / line,
        "cpu_fraction_at_target": frac,
        "meets_target": frac <= 1.0,
    }


def _summary(ns: list[int]) -> dict[str, float]:
    s = sorted(ns)
    return {"median_us": s[len(s) // 2] / 1e3, "p99_us": s[min(len(s) - 1, int(len(s) * 0.99))] / 1e3,
            "max_us": s[-1] / 1e3, "n": len(s)}


if __name__ == "__main__":
    stages = {k: _summary(v) for k, v in bench_stages().items()}
    every = tuple(DeviceConfig(name=p, port="x", baud=921600, protocol=p)
                  for p in ("tag", "base", "jy901", "nlink", "ms5611", "dwm1001-lec", "trek1000"))
    print(json.dumps({"stages": stages, "throughput_default_cell": throughput(),
                      "throughput_every_protocol_at_921600": throughput(every)["measured_bytes_per_s"]}, indent=1))
