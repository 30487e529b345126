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


MCAP_MAGIC = b"\x89MCAP0\r\n"


def is_mcap(path: str | Path) -> bool:
    """True when the file starts with the MCAP magic; InputError when it is named .mcap but does not."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            magic = f.read(len(MCAP_MAGIC))
    except (FileNotFoundError, IsADirectoryError):
        return False  # the reader that follows names the problem
    if magic == MCAP_MAGIC:
        return True
    if path.suffix.lower() == ".mcap":
        raise InputError("not an MCAP recording (the file does not start with the MCAP magic bytes)", file=path)
    return False


def read_recording(path: Path, cell: Cell) -> SensorLog:
    """An MCAP recording as a sensor log, every chunk CRC-checked; what could not be read is said on stderr."""
    try:
        from hrc_localizer.runtime.recording import RecordingInfo, read_recording_as_log, recording_loss
    except ImportError:
        raise InputError("reading MCAP recordings needs the runtime (not installed in this build)", file=path) from None
    info = RecordingInfo()
    log = read_recording_as_log(path, cell, info=info, validate_crcs=True)
    loss = recording_loss(info)
    if loss:
        note(f"warning: {path}: {loss}")
    return log


def load_inputs(log_path: str, cell_path: str) -> tuple[Cell, SensorLog]:
    cell = load_cell(cell_path)
    path = Path(log_path)
    if is_mcap(path):
        return cell, read_recording(path, cell)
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


def within(lo: float, hi: float):
    """argparse type: a number in [lo, hi]."""
    def parse(value: str) -> float:
        v = positive(value)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{value!r} must be between {lo:g} and {hi:g}")
        return v
    return parse


def positive_int(value: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{value!r} must be at least 1")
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


# said by `run` and `campaign` when asked for Z_d along the normal (docs/robot_bridge.md, "Z_d along the normal")
Z_D_ALONG_NORMAL_WARNING = ("WARNING: --z-d-along normal is not safe for use: its 10^4-run campaign found a "
                            "violation (the estimate 0.7 m off while its covariance pointed elsewhere); "
                            "kept for study (docs/robot_bridge.md)")
