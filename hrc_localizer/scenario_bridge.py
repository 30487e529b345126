"""Conversion from the validated `Cell` to the simulator's plain `scenarios.CellSpec` (the simulator sits
below the estimation core and never imports it)."""
from __future__ import annotations

from hrc_localizer.cell import Cell, RobotConfig


def to_cell_spec(cell: Cell):
    from scenarios import CellSpec
    robot = cell.robot or RobotConfig()
    return CellSpec(anchors={a.id: a.position_m for a in cell.anchors},
                    base_height_m=cell.barometer.base_height_m,
                    robot_base_position_m=robot.base_position_m, robot_base_rpy_deg=robot.base_rpy_deg,
                    name=cell.name)
