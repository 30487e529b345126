"""`run`: the whole cell -- simulated devices (bytes) -> parsers -> localizer -> safety monitor -> simulated
Panda -- on the fixed-rate loop, everything recorded to MCAP (see docs/runtime.md)."""
from __future__ import annotations

import argparse
from pathlib import Path

from hrc_localizer.cli._common import Z_D_ALONG_NORMAL_WARNING, note, positive
from hrc_localizer.errors import InputError

COMMAND = "run"
HELP = "run the cell on a scenario or live: devices -> localizer -> safety monitor -> Panda, recorded to MCAP"
DESCRIPTION = HELP + """

Simulated mode (default) runs as fast as the CPU allows on a manual clock; --realtime paces the same loop
on the monotonic clock (1 kHz monitor, 20 Hz localizer, sleep-then-spin). --live reads the tag and base
from the serial ports of the cell's [devices] tables, in real time, until --duration or Ctrl-C, with the
simulated Panda doing its pick-and-place cycle (docs/runtime.md: plugging in a real robot). --log drives the
whole runtime from a CSV sensor log instead of the simulated devices (the log's first record at loop time 0,
as fast as possible), against the simulated Panda doing the default cycle: with truth columns the summary
counts violations against them, so anyone can attack the system with a log they wrote. The summary (JSON) has the
contract keys of docs/formats.md section 5.6: violations, min_separation_m, scaled_fraction, stopped_fraction, task_time_ratio,
deadline_misses, tick_p99_us, and more. `replay RUN.mcap --check` re-runs the recording.
"""



# the scenarios named here are checked against scenarios.list_scenarios() by the tests (importing the
# simulator to build the help text would cost every command a second or two)
SCENARIO_HELP = ("task1|task2|task3 (drill tasks), arm1|arm2|arm3 (the tag on the arm), handover|reach-in|lunge|"
                 "occluded-approach|dropout-near (near field); `hrc-localizer simulate --list` describes them")


def add_arguments(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--scenario", help=SCENARIO_HELP)
    what.add_argument("--live", action="store_true",
                      help="the cell's [devices] on their serial ports, in real time (needs --cell)")
    what.add_argument("--log", metavar="LOG.csv",
                      help="drive the run from a CSV sensor log (needs --cell with a [robot] table)")
    p.add_argument("--seed", type=int, default=1, help="scenario seed (default 1)")
    p.add_argument("--method", help="estimator (default: the recommended one); e.g. wls, lskf, robust-ekf")
    p.add_argument("--model", help="learned model (.onnx) for learned methods")
    p.add_argument("--uncertainty", metavar="FILE|none",
                   help="uncertainty calibration file for the estimate's covariance (default: the shipped one; "
                        "none: the estimator's own covariance)")
    p.add_argument("--cell", help="cell file (default: the paper's cell with its [robot] table)")
    p.add_argument("--duration", type=positive,
                   help="seconds to run (default: the whole scenario; live: until Ctrl-C)")
    p.add_argument("--realtime", action="store_true", help="pace the loop on the monotonic clock (wall time)")
    p.add_argument("--monitor-parts", choices=("closest", "near"), default="closest",
                   help="robot parts the safety monitor holds to their own S_p: the capsule closest to the hand "
                        "(default) or also every capsule within 0.5 m of it (safer, ~2.4x the CPU of a headless run; "
                        "docs/robot_bridge.md)")
    p.add_argument("--z-d-along", choices=("largest_axis", "normal"), default="largest_axis",
                   help="Z_d on the covariance's largest axis (default) or along the hand-robot normal, with the "
                        "calibration fitted for it ([along_normal] tables). NOT SAFE for use: its campaign found a "
                        "violation (the estimate 0.7 m off while its covariance pointed elsewhere; "
                        "docs/robot_bridge.md, 'Z_d along the normal'); kept for study")
    p.add_argument("--robot", choices=("sim", "franka"), default="sim",
                   help="sim: the simulated Panda (default); franka: a real Panda through pylibfranka, whose 1 kHz "
                        "control cycle paces the loop (needs --robot-ip and the franka extra)")
    p.add_argument("--robot-ip", help="the Panda's FCI address (with --robot franka)")
    p.add_argument("--robot-interface", choices=("position", "velocity"), default="position",
                   help="the Franka joint control interface the commands stream to (default position)")
    p.add_argument("--foxglove", action="store_true",
                   help="also serve the topics live over the Foxglove WebSocket on localhost (needs foxglove-sdk)")
    p.add_argument("--out", required=True, help="recording RUN.mcap (rotated parts RUN-001.mcap, ... with --max-bytes)")
    p.add_argument("--summary", help="write the safety summary JSON here")
    p.add_argument("--max-bytes", type=int, default=0, help="rotate the recording when a part exceeds this size")
    p.add_argument("--fault", action="append", default=[], metavar="PORT:START-END",
                   help="silence a simulated port over a window of seconds, e.g. tag:5-7 (repeatable)")
    p.add_argument("--no-plot", action="store_true", help="do not write the overview plot RUN.png")
    p.add_argument("--no-scene", action="store_true", help="do not record the Foxglove display topics")


def _check_franka(args) -> None:
    """Everything a real-robot run needs, before anything connects or starts."""
    if not args.robot_ip:
        raise InputError("--robot franka needs --robot-ip (the Panda's FCI address)")
    if args.log:
        raise InputError("--robot franka runs in real time: drive it with --scenario (simulated sensors) or --live")
    if args.scenario:
        from hrc_localizer.runtime.programs import program_for
        if program_for(args.scenario).kind != "cycle":
            raise InputError(f"scenario {args.scenario!r} scripts the arm itself: a real robot runs a work cycle")
    try:
        import pylibfranka  # noqa: F401
    except ImportError:
        raise InputError("--robot franka needs pylibfranka: pip install 'hrc-localizer[franka]'") from None


def run(args) -> int:
    import scenarios
    from hrc_localizer.runtime.params import RuntimeParams
    from hrc_localizer.runtime.session import RunOptions, run as run_session
    from hrc_localizer.runtime.health import health_warnings
    from hrc_localizer.runtime.verdict import format_summary, verdict

    if args.live or args.log:
        which = "--live" if args.live else "--log"
        if not args.cell:
            raise InputError(f"{which} needs --cell CELL.toml" + (" with the [devices] of the tag and the base"
                                                                  if args.live else " with the cell's [robot] table"))
        if args.fault:
            raise InputError(f"--fault silences simulated ports; it does not apply to {which}")
    elif args.scenario not in scenarios.list_scenarios():
        raise InputError(f"unknown scenario {args.scenario!r} (known: {', '.join(scenarios.list_scenarios())})")
    if args.seed < 0:
        raise InputError(f"--seed must be non-negative, got {args.seed}")
    if args.robot == "franka":
        _check_franka(args)
    elif args.robot_ip:
        raise InputError("--robot-ip is for --robot franka")
    if args.max_bytes < 0:
        raise InputError("--max-bytes must be >= 0")
    if args.foxglove:
        from hrc_localizer.runtime.foxglove_live import available
        ok, why = available()
        if not ok:
            raise InputError(f"--foxglove: {why}")
    try:
        params = RuntimeParams(max_bytes=args.max_bytes, scene_period_ns=0 if args.no_scene else RuntimeParams().scene_period_ns)
        from hrc_localizer.runtime.devices import BASE_PORT, TAG_PORT, Outage
        for f in args.fault:
            if Outage.parse(f).port not in (TAG_PORT, BASE_PORT):
                raise ValueError(f"fault {f!r}: no simulated port {Outage.parse(f).port!r} (ports: {TAG_PORT}, {BASE_PORT})")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    opts = RunOptions(scenario=args.scenario, seed=args.seed, method=args.method, duration_s=args.duration,
                      realtime=args.realtime, foxglove=args.foxglove, out=args.out, summary=args.summary,
                      cell=args.cell, model=args.model, faults=tuple(args.fault), plot=not args.no_plot, params=params,
                      live=args.live, log=args.log, robot=args.robot, robot_ip=args.robot_ip,
                      robot_interface=args.robot_interface, uncertainty=args.uncertainty,
                      monitor_parts=args.monitor_parts, z_d_along=args.z_d_along)
    if args.z_d_along == "normal":
        note(Z_D_ALONG_NORMAL_WARNING)
    if args.live:
        until = f"for {args.duration:g} s" if args.duration else "until Ctrl-C"
        note(f"run live on the devices of {args.cell} {until}")
    elif args.log:
        note(f"run on the log {args.log} in {args.cell}: simulated (as fast as possible)")
    else:
        mode = ("paced by the robot" if args.robot == "franka" else "realtime" if args.realtime
                else "simulated (as fast as possible)")
        note(f"run {args.scenario} seed {args.seed}: {mode}")

    since = [0]

    def progress(t_ns, trace):
        """What the scale did since the previous line (the instantaneous value hides stops between lines)."""
        window, since[0] = trace.scale[since[0]:], len(trace.scale)
        n = max(len(window), 1)
        stopped = sum(s <= 0.0 for s in window) / n
        slowed = sum(0.0 < s < 1.0 for s in window) / n
        note(f"  t = {t_ns / 1e9:6.1f} s  full speed {1 - stopped - slowed:6.1%}  slowed {slowed:6.1%}  "
             f"stopped {stopped:6.1%}  now {trace.scale[-1]:.2f} ({trace.reason[-1]})")
        for warning in health_warnings(trace.sensor_states):
            note(f"  warning: {warning}")

    summary, parts = run_session(opts, note=note, progress=progress)
    plot = None
    if opts.plot:
        from hrc_localizer.runtime.incident import overview_plot
        plot = overview_plot(parts[0], Path(parts[0]).with_suffix(".png"), verdict(summary)[1])
    print(format_summary(summary))
    note(f"recording: {', '.join(str(p) for p in parts)}")
    if args.summary:
        note(f"summary:   {args.summary}")
    if plot:
        note(f"plot:      {plot}")
    elif opts.plot:
        note("plot:      skipped (matplotlib not installed)")
    note(f"inspect:   hrc-localizer replay {parts[0]} --check   |   hrc-localizer replay {parts[0]} --at T")
    return 0
