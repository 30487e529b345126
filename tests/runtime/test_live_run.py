"""`run --live`: the cell's [devices] on serial ports (two pseudo-terminals fed by a thread that plays the
tag and the base microcontrollers), in real time, end to end: recording, estimate, replay."""
from __future__ import annotations

import json
import os
import threading

import numpy as np

import scenarios
from firmware_io.parsers.tag_frame import BaseEncoder, TagEncoder
from firmware_io.records import BaroSample, RangeFrame
from hrc_localizer.cell import load_cell
from hrc_localizer.height import height_to_pressure_pa
from hrc_localizer.runtime.recording import read_messages
from hrc_localizer.runtime.replay import replay

from tests.runtime.conftest import run_cli

HAND_M = np.array([-2.0, -1.8, 1.2])  # where the simulated tag sits (world frame, m): ~3 m from the robot


RANGE_NOISE_SD_M = 0.02  # a real UWB module never repeats a range to the millimetre (the integrity monitor
PRESSURE_NOISE_SD_PA = 1.5  # flags frozen values), nor an MS5611 its pressure


def _feed(tag_fd: int | None, base_fd: int, anchors: dict, base_height_m: float, stop: threading.Event) -> None:
    """20 Hz tag frames (noisy ranges to every anchor, tag barometer) and base-barometer frames, as bytes;
    base frames only when `tag_fd` is None (a tag that is gone)."""
    amap = {str(i): a for i, a in enumerate(anchors)}
    tag, base = TagEncoder(anchor_map=amap), BaseEncoder()
    true_ranges = {a: float(np.linalg.norm(HAND_M - p)) for a, p in anchors.items()}
    rng = np.random.default_rng(5)
    k = 0
    while not stop.is_set():
        t_us = k * 50_000
        ranges = {a: r + rng.normal(0.0, RANGE_NOISE_SD_M) for a, r in true_ranges.items()}
        p_tag, p_base = (height_to_pressure_pa(h) + rng.normal(0.0, PRESSURE_NOISE_SD_PA) for h in (HAND_M[2], base_height_m))
        if tag_fd is not None:
            os.write(tag_fd, tag.encode(t_us, ranges=RangeFrame(0, ranges), baro=BaroSample(0, "tag", p_tag, 21.0)))
        os.write(base_fd, base.encode(t_us, baro=BaroSample(0, "base", p_base, 21.0)))
        k += 1
        stop.wait(0.05)


def live_cell(tmp_path):
    """(cell, anchor positions, cell file, (tag master, slave), (base master, slave)): the paper cell with
    `[devices.tag]` and `[devices.base]` on two fresh pseudo-terminals (the caller closes the four fds)."""
    cell = load_cell(scenarios.default_cell_path())
    anchors = {a.id: np.asarray(a.position_m) for a in cell.anchors}
    (tag_m, tag_s), (base_m, base_s) = os.openpty(), os.openpty()
    amap = ", ".join(f'"{i}" = "{a}"' for i, a in enumerate(anchors))
    cell_file = tmp_path / "live-cell.toml"
    cell_file.write_text(cell.to_toml() + f"""
[devices.tag]
port = "{os.ttyname(tag_s)}"
baud = 921600
protocol = "tag"
anchor_map = {{ {amap} }}

[devices.base]
port = "{os.ttyname(base_s)}"
baud = 921600
protocol = "base"
""")
    return cell, anchors, cell_file, (tag_m, tag_s), (base_m, base_s)


def test_a_live_run_records_localises_and_replays(tmp_path):
    cell, anchors, cell_file, (tag_m, tag_s), (base_m, base_s) = live_cell(tmp_path)
    stop = threading.Event()
    feeder = threading.Thread(target=_feed, args=(tag_m, base_m, anchors, cell.barometer.base_height_m, stop),
                              daemon=True)
    feeder.start()
    rec, summ = tmp_path / "live.mcap", tmp_path / "live.json"
    try:
        assert run_cli("run", "--live", "--cell", cell_file, "--method", "wls", "--duration", 2.5, "--out", rec,
                       "--summary", summ, "--no-plot") == 0
    finally:
        stop.set()
        feeder.join(2.0)
        for fd in (tag_m, tag_s, base_m, base_s):
            os.close(fd)
    info, msgs = read_messages(rec)
    topics = {m[0] for m in msgs}
    assert {"/raw/tag", "/raw/base", "/sensors/uwb", "/sensors/baro_tag", "/sensors/baro_base",
            "/localizer/estimate", "/safety/scale"} <= topics
    assert info.run_spec().mode == "live" and "/truth/hand" not in topics
    missed = json.loads(summ.read_text())["deadline_misses_by_loop"]  # real time: a busy machine can miss one
    est = [m[3] for m in msgs if m[0] == "/localizer/estimate"]
    assert len(est) + missed["localizer"] == 50  # 2.5 s at 20 Hz
    good = [e for e in est if e["status"] != "lost"]
    assert len(good) > 20, [e["reason"] for e in est[-3:]]
    assert np.linalg.norm(np.asarray(good[-1]["p_m"]) - HAND_M) < 0.2
    scale = [m[3]["scale"] for m in msgs if m[0] == "/safety/scale"]
    # it starts stopped (no hand yet, then a wide covariance) and moves once the estimate has settled; not
    # necessarily at the last tick: on a loaded machine a late estimate stops the arm again (fail-safe)
    assert len(scale) + missed["monitor"] == 2500 and scale[0] == 0.0 and max(scale) > 0.2
    res = replay(rec)  # raw bytes -> parsers -> pipeline, as for a simulated run
    assert res.ok and res.tolerance == 0.0, res.report()
