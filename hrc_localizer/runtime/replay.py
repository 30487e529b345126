"""Replay: re-run the pipeline on a recording's inputs and compare every output with the recorded one.

The recording is read linearly in file order (= the order the loop consumed and produced data), across
rotated parts and up to the last flush of a truncated file. Inputs drive the same stage objects `run`
used (`stages.LocalizerStage`, `stages.MonitorStage`), built by `compose.build_pipeline` from the run spec
in the recording's metadata (`spec.RunSpec.from_metadata`: a recording without one, or of a spec version
this code does not know, is refused):

    /raw/<port>          bytes -> parsers -> front end (as consumed)        input
    /sensors/*           parsed records                                     output when raw bytes exist, else input
    /localizer/estimate  marks a 20 Hz tick at its log_time: tick, compare  output (estimate, /runtime/status)
    /robot/joint_state   the robot's state at a 1 kHz tick (log_time)       input -> monitor tick, program step
    /safety/separation, /safety/scale                                       output
    /truth/hand, /viz/*  passed through, not compared

Deterministic estimators are compared exactly (the JSON values, i.e. bit-identical floats); learned ones
(ONNX Runtime: not bit-exact across builds) within the spec's `estimator.tolerance_m` on every number of
the estimate and everything downstream. `/runtime/status` is compared without its timing fields (deadline
misses, late ticks), which depend on the machine, not on the data.

What a check covers:

* a recording gap (`/runtime/log_gap`: the recorder dropped log records while its writer was behind): the
  check compares everything before the first gap and stops there, since the inputs inside it are missing
  and the pipeline's state after it cannot be rebuilt. The rest is read, not compared; the report gives
  every gap (when, what was dropped) and how much was not checked. A gap alone does not fail the check:
  the recording says exactly what it lacks, and what could be compared matched;
* a truncated recording (a killed run): compared up to its last flush;
* a damaged one (a CRC mismatch, an undecodable record or message): compared up to the damage, and the
  check FAILS: the recording is not what was written;
* a recording without messages is an `InputError` (there is nothing to check).

`--out` may not name the recording itself or one of its parts (the writer would destroy it).
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections import Counter, defaultdict, deque
from dataclasses import dataclass, field

import numpy as np

from hrc_localizer.runtime import topics as T
from hrc_localizer.runtime.recording import RecordingInfo, iter_recording

TIMING_FIELDS = ("deadline_misses", "late_ticks", "host_minus_tick_ns")
PROGRESS_EVERY_NS = 10_000_000_000  # log time between two progress notes
COMPARED = {T.ESTIMATE, T.INTEGRITY, T.STATUS, T.SEPARATION, T.SCALE, T.JOINT_STATE, *T.SENSOR_TOPICS}


@dataclass
class ReplayResult:
    """Counts per topic of compared messages and mismatches, with the first few differences."""

    compared: Counter = field(default_factory=Counter)
    mismatched: Counter = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)
    missing: Counter = field(default_factory=Counter)     # recorded outputs the replay did not produce
    extra: Counter = field(default_factory=Counter)       # replayed outputs absent from the recording
    info: RecordingInfo | None = None
    tolerance: float = 0.0
    ticks: Counter = field(default_factory=Counter)
    code_changed: bool = False
    exact: Counter = field(default_factory=Counter)       # bit-identical messages (also under a tolerance)
    gaps: list[dict] = field(default_factory=list)        # the recording's /runtime/log_gap markers
    unchecked: Counter = field(default_factory=Counter)   # messages after the first gap: read, not compared
    damaged: str = ""                                     # why reading stopped at damaged data ("" if not)

    @property
    def ok(self) -> bool:
        return not (self.damaged or sum(self.mismatched.values()) or sum(self.missing.values())
                    or sum(self.extra.values()))

    def report(self) -> str:
        n = sum(self.compared.values())
        how = "exactly" if self.tolerance == 0 else f"within {self.tolerance:g} (learned estimator)"
        lines = [f"replayed {self.ticks['localizer']} localizer ticks and {self.ticks['monitor']} monitor ticks; "
                 f"compared {n} messages on {len(self.compared)} topics {how}"]
        if self.info is not None and self.info.truncated:
            lines.append(f"recording truncated (read up to the last flush): {self.info.truncation_detail}")
        if self.damaged:
            lines.append(f"recording DAMAGED: {self.damaged}")
        for g in self.gaps:
            lines.append(f"recording gap: log records from {g['first_dropped_ns'] / 1e9:.3f} s to "
                         f"{g['last_dropped_ns'] / 1e9:.3f} s were not recorded ({g['dropped_total']} dropped: "
                         + ", ".join(f"{tp} {k}" for tp, k in g["dropped"].items()) + ")")
        if self.gaps:
            end = self.info.last_log_time_ns if self.info is not None and self.info.last_log_time_ns is not None else 0
            start = self.gaps[0]["first_dropped_ns"]
            lines.append(f"checked up to the first gap ({start / 1e9:.3f} s); the {max(end - start, 0) / 1e9:.3f} s "
                         f"after it ({sum(self.unchecked.values())} messages) were not checked: the inputs inside "
                         "the gap are missing, so the pipeline's state after it cannot be rebuilt")
        if self.code_changed:
            lines.append("note: the source code differs from the build that made this recording (build.source_sha256): "
                         "differences can come from code changes, not only from non-reproducibility")
        for tp in sorted(self.compared):
            bad = self.mismatched[tp]
            lines.append(f"  {tp:22s} {self.compared[tp]:7d} compared, {self.exact[tp]:7d} bit-identical, {bad} different")
        for tp, k in sorted(self.missing.items()):
            lines.append(f"  {tp}: {k} recorded messages were not reproduced")
        for tp, k in sorted(self.extra.items()):
            lines.append(f"  {tp}: {k} replayed messages are not in the recording")
        lines += ["  first differences:"] + [f"    {e}" for e in self.examples[:8]] if self.examples else []
        verdict = "PASS" if self.ok else "FAIL"
        if self.ok and self.gaps:
            verdict += f" up to the first recording gap at {self.gaps[0]['first_dropped_ns'] / 1e9:.3f} s"
        lines.append("replay check: " + verdict)
        return "\n".join(lines)


def _close(a, b, tol: float) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], tol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y, tol) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None or isinstance(a, str) or isinstance(b, str):
            return a == b
        return math.isclose(float(a), float(b), rel_tol=tol, abs_tol=tol)
    return a == b


def _strip_timing(msg: dict) -> dict:
    return {k: v for k, v in msg.items() if k not in TIMING_FIELDS}


def _diff(a, b, path="") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k}: present only in {'recorded' if k in a else 'replayed'}"
            if a[k] != b[k]:
                return _diff(a[k], b[k], f"{path}.{k}")
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            if x != y:
                return _diff(x, y, f"{path}[{i}]")
    return f"{path}: recorded {a!r} replayed {b!r}"


def _refuse_overwriting(path, out) -> None:
    """Neither `out` nor the rotated parts next to it (which the writer deletes) may be a part of the
    recording at `path`."""
    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime.recording import part_paths

    def ids(paths):
        return {(st.st_dev, st.st_ino) for st in (q.stat() for q in paths if q.exists())}
    if ids(part_paths(path)) & ids(part_paths(out)):
        raise InputError(f"--out would overwrite the recording being replayed ({path}); choose another file",
                         file=out)


def replay(path, out: str | None = None, note=None, progress_every_ns: int = PROGRESS_EVERY_NS) -> ReplayResult:
    """Re-run the recording at `path` (first part); optionally write the replayed run to `out`.
    `note(text)` receives progress every `progress_every_ns` of log time."""
    from robot_bridge.records import JointState
    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime import compose
    from hrc_localizer.runtime.recording import Recorder
    from hrc_localizer.runtime.provenance import source_sha256
    from hrc_localizer.runtime.spec import RunSpec

    if out is not None:
        _refuse_overwriting(path, out)
    info = RecordingInfo()
    msgs = iter_recording(path, info)
    first = next(msgs, None)  # reading the first message also reads the metadata before it
    res = ReplayResult(info=info)
    spec = RunSpec.from_metadata(info.metadata, source=str(path))
    if first is None and not info.corrupt:
        raise InputError("the recording has no messages (metadata only): nothing to replay", file=path)
    recorded_src = info.metadata.get("build", {}).get("source_sha256")
    res.code_changed = bool(recorded_src) and recorded_src != source_sha256()
    res.tolerance = spec.estimator.tolerance_m
    produced: dict[str, deque] = defaultdict(deque)
    writer = (Recorder(out, {**info.metadata, "replay": {"of": str(path)}}, flush_period_ns=spec.runtime.flush_period_ns)
              if out else None)

    def emit(topic, log_time, publish_time, msg):
        if writer is not None:
            writer.write(topic, log_time, publish_time, msg)
        if topic in COMPARED:
            produced[topic].append(json.loads(T.message_bytes(topic, msg)))

    pipeline = compose.build_pipeline(spec, emit)
    localizer, mon = pipeline.localizer, pipeline.monitor.stage
    has_raw = bool(spec.devices)
    tol = res.tolerance

    def compare(topic, recorded):
        q = produced[topic]
        if not q:
            res.missing[topic] += 1
            return
        mine = q.popleft()
        if spec.version < 3 and topic == T.SEPARATION:
            mine.pop("assumed_approach_speed_mps", None)  # not recorded before run-spec version 3
        if topic == T.STATUS:
            recorded, mine = _strip_timing(recorded), _strip_timing(mine)
        res.compared[topic] += 1
        exact = recorded == mine
        res.exact[topic] += exact
        same = exact or (tol > 0 and _close(recorded, mine, tol))
        if not same:
            res.mismatched[topic] += 1
            if len(res.examples) < 20:
                res.examples.append(f"{topic} t_ns={recorded.get('t_ns')}: {_diff(recorded, mine)}")

    def messages():
        if first is not None:
            yield first
        yield from msgs

    checking, next_note = True, progress_every_ns
    of = f" of {spec.duration_s:.0f} s" if spec.mode == "simulated" else ""  # (a live run's length is open)
    for topic, log_time, publish_time, data in messages():
        if note is not None and log_time >= next_note:
            next_note = (log_time // progress_every_ns + 1) * progress_every_ns
            note(f"replay: {log_time / 1e9:.0f} s{of}")
        try:
            m = json.loads(data)
        except ValueError as exc:  # bytes that passed the CRCs but are no JSON message
            res.damaged = f"message on {topic} at log time {log_time / 1e9:.3f} s is not JSON ({exc})"
            break
        if topic == T.LOG_GAP:
            res.gaps.append(m)
            if checking:  # what was produced for inputs just before the gap has no recorded twin
                checking = False
                produced.clear()
            continue
        if not checking:
            res.unchecked[topic] += 1
            continue
        if topic.startswith(T.RAW_PREFIX):
            localizer.capture(log_time, T.raw_from_msg(m))
        elif topic == T.SOURCE_STATUS:
            localizer.source_status(log_time, T.source_status_from_msg(m))
        elif topic in T.SENSOR_TOPICS:
            if not has_raw:  # a recording of parsed records (run --log): they are its inputs
                localizer.record(log_time, T.record_from_msg(topic, m))
            compare(topic, m)
        elif topic == T.ESTIMATE:
            localizer.tick(log_time)
            res.ticks["localizer"] += 1
            compare(topic, m)
        elif topic in (T.INTEGRITY, T.STATUS):
            compare(topic, m)
            offset = m.get("host_minus_tick_ns", 0) if topic == T.STATUS else 0
            if offset and localizer.hand is not None:  # robot-paced: the hand on the robot's time, as recorded
                localizer.hand = dataclasses.replace(localizer.hand, t_ns=localizer.hand.t_ns - offset)
        elif topic == T.JOINT_STATE:
            dd = m.get("ddq_radps2")
            js = JointState(int(m["t_ns"]), np.array(m["q_rad"], float), np.array(m["dq_radps"], float),
                            None if dd is None else np.array(dd, float))
            mon.tick(log_time, js, localizer.hand)
            res.ticks["monitor"] += 1
            compare(topic, m)
        elif topic in (T.SEPARATION, T.SCALE):
            compare(topic, m)
        elif writer is not None:  # truth, display: passed through
            writer.write(topic, log_time, publish_time, data)
        if writer is not None:
            writer.tick(log_time)
    if writer is not None:
        writer.close()
    res.damaged = res.damaged or info.corrupt
    for topic, q in produced.items():
        # a truncated or damaged recording may end inside a tick: what that tick produced has no recorded twin
        if q and not ((info.truncated or res.damaged) and len(q) <= 2):
            res.extra[topic] += len(q)
    return res
