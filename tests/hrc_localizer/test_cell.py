"""The cell file's [room] box and robot placement: parsed, written back, and refused when impossible."""
from __future__ import annotations

import pytest

from hrc_localizer.cell import parse_cell
from hrc_localizer.errors import InputError
from tests.hrc_localizer import synth as S

ANCHORS_ONLY = S.PAPER_CELL_TOML.split("[room]")[0]


def test_room_box_round_trips_and_reaches_the_simulator():
    from hrc_localizer.scenario_bridge import to_cell_spec
    cell = parse_cell(S.PAPER_CELL_TOML)
    assert cell.room.min_m == (-3.5, -2.5, 0.0) and cell.room.max_m == (3.5, 2.5, 2.6)
    assert parse_cell(cell.to_toml()).room == cell.room
    lo, hi = to_cell_spec(cell).room_box()
    assert lo.tolist() == [-3.5, -2.5, 0.0] and hi.tolist() == [3.5, 2.5, 2.6]


def test_without_a_room_the_simulator_derives_one_from_the_anchors():
    from hrc_localizer.scenario_bridge import to_cell_spec
    cell = parse_cell(ANCHORS_ONLY)
    assert cell.room is None
    lo, hi = to_cell_spec(cell).room_box()
    assert lo.tolist() == pytest.approx([-2.985, -2.985, 0.0]) and hi.tolist() == pytest.approx([2.985, 2.985, 2.6])


@pytest.mark.parametrize("room, why", [
    ("min_m = [0, 0, 0]\nmax_m = [1, 1, 0]", r"key 'room'.*below max_m"),
    ("min_m = [0, 0, 0]", r"key 'room.max_m'.*missing"),
    ("min_m = [0, 0, 0]\nmax_m = [1, 1, 1]\nceiling_m = 3", r"key 'room.ceiling_m'.*unknown"),
])
def test_a_broken_room_is_refused_naming_the_key(room, why):
    with pytest.raises(InputError, match=why):
        parse_cell(ANCHORS_ONLY + "[room]\n" + room + "\n")


@pytest.mark.parametrize("base", ["[1e6, 0.6, 0.75]", "[700.0, 600.0, 750.0]"])  # a typo; millimetres
def test_a_robot_base_far_outside_the_cell_is_refused(base):
    with pytest.raises(InputError, match=r"key 'robot.base_position_m'.*outside"):
        parse_cell(S.PAPER_CELL_TOML + f"[robot]\nbase_position_m = {base}\n")
    with pytest.raises(InputError, match=r"outside the anchors' extent"):
        parse_cell(ANCHORS_ONLY + f"[robot]\nbase_position_m = {base}\n")


def test_a_robot_on_its_table_in_the_cell_is_accepted_and_defaults_come_from_robot_bridge():
    from robot_bridge.panda_model import DEFAULT_BASE_RPY_DEG
    cell = parse_cell(S.PAPER_CELL_TOML + "[robot]\nbase_position_m = [0.7, 0.6, 0.75]\n")
    assert cell.robot.base_position_m == (0.7, 0.6, 0.75) and cell.robot.base_rpy_deg == DEFAULT_BASE_RPY_DEG


DEVICE = '[devices.tag]\nport = "/dev/ttyUSB0"\nbaud = 921600\nprotocol = "tag"\n'


def test_an_anchor_map_naming_an_unknown_anchor_is_refused():
    with pytest.raises(InputError, match=r"key 'devices.tag.anchor_map'.*anchor\(s\) E that the cell does not have"):
        parse_cell(S.PAPER_CELL_TOML + DEVICE + 'anchor_map = { "0" = "A", "1" = "E" }\n')
    with pytest.raises(InputError, match=r"key 'devices.tag'"):
        parse_cell(S.PAPER_CELL_TOML + DEVICE + 'anchor_map = "abc"\n')


def test_device_timing_keys_survive_writing_the_cell_back():
    cell = parse_cell(S.PAPER_CELL_TOML + DEVICE + "read_timeout_s = 0.2\nreconnect_s = 1.5\nread_size = 512\n")
    again = parse_cell(cell.to_toml()).devices[0]
    assert (again.read_timeout_s, again.reconnect_s, again.read_size) == (0.2, 1.5, 512)
