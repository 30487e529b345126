"""Helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrc_localizer.cell import Cell, load_cell
from hrc_localizer.errors import InputError
from hrc_localizer.sensor_log import SensorLog, read_sensor_log


def note(message: str) -> None:
    """Progress and diagnostics go to stderr so stdout stays machine-readable."""
    print(message, file=sys.stderr)


def load_inputs(log_path: str, cell_path: str) -> tuple[Cell, SensorLog]:
    cell = load_cell(cell_path)
    path = Path(log_path)
    if path.suffix.lower() == ".mcap":
        try:
            from hrc_localizer.runtime.recording import read_recording_as_log
        except ImportError:
            raise InputError("reading MCAP recordings needs the runtime (not installed in this build)", file=path) from None
        return cell, read_recording_as_log(path, cell)
    log = read_sensor_log(path, cell)
    if log.ignored_columns:
        note(f"note: {path}: ignoring columns of anchors not in {cell_path}: {', '.join(log.ignored_columns)}")
    return cell, log


def positive(value: str) -> float:
    """argparse type: a positive finite number (argparse turns the error into a one-line usage error)."""
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"{value!r} must be a positive number")
    return v


def output_path(value: str, what: str = "output file") -> Path:
    """`value` as a path a file can be written to, checked before any work starts: its directory exists and
    it is not itself a directory (InputError otherwise)."""
    path = Path(value)
    if path.is_dir():
        raise InputError(f"is a directory, not a {what}", file=path)
    if not path.parent.is_dir():
        raise InputError(f"cannot write the {what}: directory {path.parent} does not exist", file=path)
    return path
