"""Anchors on one line (a wall): the loader accepts them only with a room on one side and a base barometer,
and every estimator that runs there folds its fixes into the room (hrc_localizer/anchor_line.py)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from hrc_localizer.cell import parse_cell
from hrc_localizer.errors import InputError
from hrc_localizer.methods import make_estimator
from hrc_localizer.pipeline import localize
from tests.hrc_localizer import synth as S

# four anchors along a wall at x ~ 1 m, slightly askew and at slightly different heights
WALL = {"A": (1.0, -2.0, 1.0), "B": (1.02, -0.6, 1.05), "C": (1.05, 0.7, 0.95), "D": (1.08, 2.1, 1.1)}
ROOM_WEST = "[room]\nmin_m = [-4.0, -4.0, 0.0]\nmax_m = [1.0, 4.0, 3.0]\n"
ROOM_EAST = "[room]\nmin_m = [1.1, -4.0, 0.0]\nmax_m = [6.0, 4.0, 3.0]\n"


def _toml(anchors, barometer="[barometer]\nbase_height_m = 1.0\n", room=ROOM_WEST) -> str:
    lines = ['name = "wall"']
    for k, p in anchors.items():
        lines += [f"[anchors.{k}]", f"position_m = {list(p)}"]
    return "\n".join(lines) + "\n" + barometer + room


def test_anchors_on_a_wall_with_a_room_on_one_side_are_accepted_and_know_the_side():
    cell = parse_cell(_toml(WALL))
    side = cell.room_side
    assert side.normal_xy[0] < -0.99  # into the room, west of the wall
    assert side.offset_m(np.array([-1.0, 0.0, 1.0])) == pytest.approx(2.04, abs=0.02)
    assert parse_cell(_toml(WALL, room=ROOM_EAST)).room_side.normal_xy[0] > 0.99
    # anchors that span the plane have no side to keep
    assert parse_cell(S.PAPER_CELL_TOML).room_side is None


@pytest.mark.parametrize("text, key, words", [
    (_toml(WALL, room=""), "anchors", r"add a \[room\]"),
    (_toml(WALL, room="[room]\nmin_m = [-4.0, -4.0, 0.0]\nmax_m = [4.0, 4.0, 3.0]\n"), "room", "behind the anchors' line"),
    (_toml(WALL, barometer="[barometer]\nstart_height_m = 1.0\n"), "barometer", "base barometer"),
    (_toml({"A": (0.0, 0.0, 0.5), "B": (0.0, 0.05, 1.5), "C": (0.05, 0.0, 2.5)}), "anchors", "one above another"),
])
def test_anchors_on_a_line_without_what_tells_the_side_are_refused_naming_the_key(text, key, words):
    with pytest.raises(InputError, match=rf"key '{key}'.*{words}"):
        parse_cell(text, "wall.toml")


def test_mirror_images_see_the_same_ranges_and_folding_is_a_reflection():
    side = parse_cell(_toml(WALL)).room_side
    p = np.array([2.0, 0.3, 1.4])  # behind the wall
    m = side.mirrored(p)
    anchors = np.array(list(WALL.values()))
    # the plane runs through the anchors' best line: ranges agree to the anchors' spread off it (~3 cm)
    assert np.abs(np.linalg.norm(anchors - p, axis=1) - np.linalg.norm(anchors - m, axis=1)).max() < 0.1
    assert side.offset_m(m) == pytest.approx(-side.offset_m(p)) and m[2] == p[2]
    cov = np.diag([0.04, 0.01, 0.09])
    q, c = side.folded(p, cov)
    assert np.allclose(q, m) and np.allclose(side.mirrored(q), p)
    assert np.allclose(np.linalg.eigvalsh(c), np.linalg.eigvalsh(cov)) and c[2, 2] == cov[2, 2]
    inside = np.array([-1.0, 0.0, 1.0])
    assert side.folded(inside, cov)[0] is inside


def _run(method, room, seed=3, integrity=False):
    cell = parse_cell(_toml(WALL, room=room))
    traj = S.circle((-0.6, 0.0, 1.1), 0.9, 16.0, z_amp_m=0.3)
    cfg = S.SynthConfig(duration_s=32.0, seed=seed, range_sd_m=0.05, baro_sd_pa=1.0, imu_rate_hz=None,
                        base_height_m=1.0)
    recs = S.sensor_records(S.generate(WALL, traj, cfg))
    from hrc_localizer.integrity import IntegrityMonitor
    monitor = IntegrityMonitor(cell) if integrity else None
    out = [e for e in localize(recs, cell, make_estimator(method, cell), monitor=monitor)
           if e.t_ns > 2e9 and np.all(np.isfinite(e.p_m))]
    truth = np.array([traj.position(e.t_ns * 1e-9) for e in out])
    return cell, out, truth


@pytest.mark.parametrize("method", ["wls", "lskf", "robust-ekf", "recommended"])
def test_every_estimator_localises_on_the_rooms_side_of_a_wall_of_anchors(method):
    cell, out, truth = _run(method, ROOM_WEST)
    p = np.array([e.p_m for e in out])
    err = np.linalg.norm(p - truth, axis=1)
    assert len(out) > 500
    assert np.sqrt(np.mean(err ** 2)) < 0.15, method
    assert min(cell.room_side.offset_m(q) for q in p) >= 0.0


def test_the_integrity_monitor_raises_no_alarm_on_a_clean_run_along_a_wall():
    """Its anchor-map check fits every swap hypothesis from the closed-form start, which anchors on a line
    leave free across the line."""
    cell, out, truth = _run("recommended", ROOM_WEST, integrity=True)
    assert len(out) > 500
    assert not [e.reason for e in out if "<->" in e.reason or str(e.status) == "lost"]
    assert np.sqrt(np.mean(np.sum((np.array([e.p_m for e in out]) - truth) ** 2, axis=1))) < 0.15


def test_the_room_decides_the_side_a_room_behind_the_wall_gives_the_mirror_image():
    """The check above could pass by luck of the start point; with the room on the other side the same
    ranges must give the tag's mirror image."""
    cell, out, truth = _run("robust-ekf", ROOM_EAST)
    p = np.array([e.p_m for e in out])
    mirrored_truth = np.array([cell.room_side.mirrored(t) for t in truth])
    assert np.sqrt(np.mean(np.sum((p - mirrored_truth) ** 2, axis=1))) < 0.15
    assert np.linalg.norm(p - truth, axis=1).min() > 1.0


@pytest.mark.parametrize("method", ["sgl", "geo-lstm"])
def test_methods_that_need_anchors_spread_in_the_plane_refuse_a_line(method):
    cell = parse_cell(_toml(WALL), "wall.toml")
    with pytest.raises(InputError, match=rf"wall.toml: '{method}' needs anchors spread.*one line \(use .*robust-ekf"):
        make_estimator(method, cell)


def test_ranges_across_the_room_are_plausible_where_the_anchors_span_less_than_it():
    from hrc_localizer.frontend import Frontend, max_plausible_range_m
    short = {"A": (1.0, -0.5, 0.6), "B": (1.02, -0.15, 0.8), "C": (1.05, 0.2, 1.0), "D": (1.08, 0.5, 1.15)}
    cell = parse_cell(_toml(short))  # a 1 m wall, the room 5 m deep behind it (RCV seq5's geometry)
    corners = [np.array(c) for c in itertools.product((-4.0, 1.0), (-4.0, 4.0), (0.0, 3.0))]
    farthest = max(float(np.linalg.norm(c - np.array(a))) for c in corners for a in short.values())
    wall_length = max(float(np.linalg.norm(np.array(a) - np.array(b))) for a in short.values() for b in short.values())
    assert wall_length + 5.0 < 6.5 < farthest  # the anchors' own extent + the margin would drop 6.5 m
    assert max_plausible_range_m(cell, 5.0) == pytest.approx(farthest + 5.0)
    fe = Frontend(cell)  # a tag in the room's far corner is seen, not dropped as impossible
    from firmware_io.records import RangeFrame
    fe.feed(RangeFrame(0, {"A": 6.5}))
    assert fe.tick(1).rejected_ranges == 0
    # without a room the anchors bound it (the paper's square: its diameter)
    assert max_plausible_range_m(S.make_cell(S.PAPER_ANCHORS), 5.0) == pytest.approx(np.hypot(4.97, 4.97) + 5.0)
