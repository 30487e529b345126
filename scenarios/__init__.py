"""The world simulator: the paper's cell (room, anchors, furniture, the worker's body, the Panda),
line of sight decided by geometry, measurement models for UWB, barometers and IMU, and the scenario
trajectories (drill tasks task1-3, robot-arm trajectories arm1-3, near-field scenarios where the hand meets
the working robot: handover, reach-in, lunge, occluded-approach, dropout-near). Emits firmware_io records
plus ground truth. Scenario definitions and every parameter live in scenarios/data/*.toml.

    import scenarios
    run = scenarios.simulate("task1", 1, cell_spec)   # cell_spec: a CellSpec (hrc_localizer converts cell files)
    run.records, run.truth, run.ranges.nlos_fraction()
    run = scenarios.simulate("handover", 17, cell_spec, **scenarios.campaign.draw("handover", 17))  # randomised

This package imports firmware_io and robot_bridge only, never hrc_localizer, and reads no cell file.
"""
from scenarios import campaign
from scenarios.config import list_scenarios
from scenarios.runner import RangeLabels, SimulatedRun, replay, simulate
from scenarios.spec import CellSpec, default_cell_path

__all__ = ["CellSpec", "RangeLabels", "SimulatedRun", "campaign", "default_cell_path", "list_scenarios", "replay",
           "simulate"]
