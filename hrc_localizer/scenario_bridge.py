"""Conversion from the validated `Cell` to the simulator's plain `scenarios.CellSpec` (the simulator sits
below the estimation core and never imports it, nor reads cell files)."""
from __future__ import annotations

from hrc_localizer.cell import Cell, RobotConfig, load_cell


def to_cell_spec(cell: Cell):
    from scenarios import CellSpec
    robot = cell.robot or RobotConfig()
    room = cell.room
    return CellSpec(anchors={a.id: a.position_m for a in cell.anchors},
                    base_height_m=cell.barometer.base_height_m,
                    robot_base_position_m=robot.base_position_m, robot_base_rpy_deg=robot.base_rpy_deg,
                    room_min_m=None if room is None else room.min_m, room_max_m=None if room is None else room.max_m,
                    name=cell.name, tag_baro_offset_m=cell.barometer.tag_offset_m)


def paper_cell_spec():
    """The packaged paper cell (`scenarios.default_cell_path()`) as the simulator's `CellSpec`."""
    import scenarios
    return to_cell_spec(load_cell(scenarios.default_cell_path()))
