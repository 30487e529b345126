"""Calibrated uncertainty: the estimator's covariance made honest for the safety monitor's Z_d.

`model` (the calibration and the shipped file that holds it), `fit` (fitting it to per-tick errors),
`collect` (running scenarios headless to gather those errors and writing the file: the
`calibrate-uncertainty` command).
"""
from hrc_localizer.uncertainty.model import (IDENTITY, SHIPPED_PATH, UNCALIBRATED, CalibrationFile,
                                             UncertaintyCalibration, load_calibration, parse_calibration)

__all__ = ["IDENTITY", "SHIPPED_PATH", "UNCALIBRATED", "CalibrationFile", "UncertaintyCalibration",
           "load_calibration", "parse_calibration"]
