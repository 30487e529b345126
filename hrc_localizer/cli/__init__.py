"""The `hrc-localizer` console command.

Every module in this package that defines `COMMAND` (the subcommand name), `HELP` (one line),
`add_arguments(parser)` and `run(args) -> int` is a subcommand; adding a subcommand is adding a file.
Bad input is reported as one line on stderr with a non-zero exit status, never a traceback
(set HRC_DEBUG=1 to see the traceback of an unexpected error).
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from hrc_localizer import __version__
from hrc_localizer.errors import InputError, RecordingError
from robot_bridge.errors import RobotFault

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_ROBOT_FAULT = 4  # the robot stopped the motion (reflex, limit, lost connection): not the user's input
EXIT_RECORDING = 5    # the recording could not be written (a full disk, a lost drive): the environment, not a defect


def _subcommand_modules():
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "COMMAND"):
            yield module


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hrc-localizer",
        description="3D hand localisation (UWB + IMU + barometers) and ISO/TS 15066 speed and separation monitoring.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _subcommand_modules():
        p = sub.add_parser(module.COMMAND, help=module.HELP, description=getattr(module, "DESCRIPTION", module.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def _bad_input_types() -> tuple[type[BaseException], ...]:
    """Error types that mean 'the user's input is bad' (each package keeps its own, leaves import nothing)."""
    types: list[type[BaseException]] = [InputError, OSError]
    for module_name, attr in (("firmware_io.errors", "ParseError"), ("robot_bridge.errors", "RobotBridgeError")):
        try:
            types.append(getattr(importlib.import_module(module_name), attr))
        except (ImportError, AttributeError):
            pass
    return tuple(types)


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, FileNotFoundError):
        return f"{exc.filename}: no such file"
    if isinstance(exc, OSError) and exc.filename:
        return f"{exc.filename}: {exc.strerror}"
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("hrc-localizer: interrupted", file=sys.stderr)
        return 130
    except RobotFault as exc:
        print(f"hrc-localizer {args.command}: robot fault: {_one_line(exc)} (the run stopped; its recording "
              "is complete up to the fault)", file=sys.stderr)
        return EXIT_ROBOT_FAULT
    except RecordingError as exc:
        print(f"hrc-localizer {args.command}: recording failed: {_one_line(exc)} (the run stopped; check the "
              "disk the recording goes to)", file=sys.stderr)
        return EXIT_RECORDING
    except _bad_input_types() as exc:
        print(f"hrc-localizer {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - the CLI promises one line, not a traceback
        if os.environ.get("HRC_DEBUG"):
            raise
        print(f"hrc-localizer {args.command}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              f"(set HRC_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
