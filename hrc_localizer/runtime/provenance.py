"""What made a recording: the run spec's metadata records plus `build` (package and library versions,
model sha256s, the sha256 of the sources), so a recording says what produced it and replay can tell a code
change from a reproducibility problem; `session` (when, on which host, which version, whether the run can
be made again) when the recording opens, and `clock` (what its log times mean) when the loop starts.

Log times are loop time, 0 at the start of the loop, and never shifted (replay and every recording
comparison rely on them). In realtime and live runs loop time is CLOCK_MONOTONIC from `clock.
log_time_zero_monotonic_ns`, so a message's UTC time is `clock.log_time_zero_utc_ns` + its log time (a
viewer that shows 1970 shows log time 0 as the epoch: add the offset). In simulated runs log time is
simulated time (faster than the wall clock): `log_time_zero_utc` only says when the loop started.
"""
from __future__ import annotations

import json
import platform
import socket
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from hrc_localizer.runtime.spec import RunSpec


SESSION_RECORD = "session"
CLOCK_RECORD = "clock"
REPRODUCIBLE_MODES = ("simulated",)  # the same spec and code make the same messages; realtime and live do not


def build_metadata(spec: RunSpec) -> dict[str, dict[str, str]]:
    """The recording's metadata: the spec's records (`cell`, `run_spec`), `build` (package and library
    versions: numpy, ONNX Runtime; model sha256s, the sha256 of the sources) and `session`."""
    from hrc_localizer import __version__
    e = spec.estimator
    models = {e.model_kind: e.model_sha256} if e.model_sha256 else {}
    build = {"package": "hrc-localizer", "version": __version__, "python": platform.python_version(),
             "numpy": np.__version__, "onnxruntime": installed_version("onnxruntime"),
             "models": json.dumps(models, sort_keys=True), "source_sha256": source_sha256()}
    for kind, sha in models.items():
        build[f"model_sha256.{kind}"] = sha
    return {**spec.to_metadata(), "build": build, SESSION_RECORD: session_record(spec, __version__)}


def installed_version(distribution: str) -> str:
    """An installed distribution's version ("" when it is not installed), read without importing it: a
    learned stage's numbers depend on the ONNX Runtime build (replay allows them a tolerance)."""
    from importlib import metadata
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return ""


def _utc(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=timezone.utc).isoformat(timespec="microseconds")


def session_record(spec: RunSpec, version: str) -> dict[str, str]:
    """When (UTC, the recording opened), where (host) and by what (version) the run was made, and whether
    running its spec again makes the same messages (simulated: yes; realtime and live depend on the
    machine's timing and on the world, but `replay --check` still re-computes their outputs from their
    recorded inputs)."""
    reproducible = spec.mode in REPRODUCIBLE_MODES
    return {"utc_opened": _utc(time.time_ns()), "host": socket.gethostname(), "version": version,
            "mode": spec.mode, "reproducible": "true" if reproducible else "false",
            "reproducible_note": ("simulated: the spec and code make the same messages" if reproducible else
                                  f"{spec.mode}: timing and inputs come from the machine and the world; "
                                  "replay --check re-computes the outputs from the recorded inputs")}


def clock_record(clock, mode: str) -> dict[str, str]:
    """What the log times of a run on `clock` (loop time) mean: UTC and CLOCK_MONOTONIC at log time 0
    (see the module doc). Call it when the loop's clock is made (loop time 0 = its origin)."""
    now_utc, now_mono, loop_now = time.time_ns(), time.monotonic_ns(), int(clock.now_ns())
    zero_utc = now_utc - loop_now  # back from loop time now to loop time 0
    out = {"log_time_zero_utc": _utc(zero_utc), "log_time_zero_utc_ns": str(zero_utc)}
    if mode in REPRODUCIBLE_MODES:
        out["log_time"] = "simulated loop time from 0 (not wall time): UTC only says when the loop started"
    else:
        out["log_time"] = "CLOCK_MONOTONIC loop time from 0: a message's UTC is log_time_zero_utc_ns + its log time"
        out["log_time_zero_monotonic_ns"] = str(now_mono - loop_now)
    return out


def source_sha256() -> str:
    """sha256 over the Python sources of the four packages (path + content, sorted): replay uses it to tell a
    code change from a reproducibility problem."""
    import hashlib
    import importlib
    h = hashlib.sha256()
    for pkg in ("firmware_io", "robot_bridge", "scenarios", "hrc_localizer"):
        root = Path(importlib.import_module(pkg).__file__).resolve().parent
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root.parent)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()
