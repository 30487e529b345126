"""MCAP topics of a cell recording (docs/formats.md section 5): names, JSON schemas and message builders.

Every channel is JSON (`message_encoding = "json"`) described by a JSON Schema (`schema encoding =
"jsonschema"`), so any tool reads a recording without this package. Message builders return plain dicts;
`encode` turns one into compact JSON bytes (NaN/inf become null: JSON has no NaN).

Contract topics (fields in docs/formats.md section 5.2; extra fields are additions, never renames):

    /sensors/uwb          t_ns, ranges_m {anchor: m}, rssi_dbm {anchor: dBm}, seq
    /sensors/baro_tag     t_ns, pressure_pa, temp_c, seq          (and /sensors/baro_base)
    /sensors/imu          t_ns, acc_mps2 [3], gyro_radps [3] | null, quat_wxyz [4] | null, seq
    /localizer/estimate   t_ns, method, p_m [3], cov_m2 [9, row-major], status, reason, age_ms
    /robot/joint_state    t_ns, q_rad [7], dq_radps [7], ddq_radps2 [7] | null
    /safety/separation    t_ns, distance_m, protective_distance_m, closest_link, input_age_ms (+ robot_bridge extras)
    /safety/scale         t_ns, scale (0..1), reason
    /truth/hand           t_ns, p_m [3]                             (simulation only)

Runtime topics: `/runtime/status` (sensor health from the watchdog, hand status given to the monitor, parse
errors, missed deadlines), `/sensors/source_status` (a serial source's connect/disconnect word about a
device, as consumed: an input of the pipeline, like the bytes), `/raw/<port>` (every chunk of device bytes as
read: t_ns, port, seq, data_b64), `/runtime/log_gap` (log records the recorder dropped while its writer was
behind: when, and how many of each topic; see `recording.Recorder`).
Display topics (Foxglove): `/viz/scene` (`foxglove.SceneUpdate`), `/viz/tf` (`foxglove.FrameTransform`).
"""
from __future__ import annotations

import base64
import json
import math
import struct
from typing import Any, Mapping

import numpy as np

from hrc_localizer.runtime.foxglove_schemas import SCENE_SCHEMA, TF_SCHEMA

UWB = "/sensors/uwb"
BARO_TAG = "/sensors/baro_tag"
BARO_BASE = "/sensors/baro_base"
IMU = "/sensors/imu"
ESTIMATE = "/localizer/estimate"
JOINT_STATE = "/robot/joint_state"
SEPARATION = "/safety/separation"
SCALE = "/safety/scale"
TRUTH = "/truth/hand"
STATUS = "/runtime/status"
INTEGRITY = "/localizer/integrity"
SOURCE_STATUS = "/sensors/source_status"
RAW_PREFIX = "/raw/"
LOG_GAP = "/runtime/log_gap"
SCENE = "/viz/scene"
TF = "/viz/tf"

SENSOR_TOPICS = (UWB, BARO_TAG, BARO_BASE, IMU)

_DUMPS = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def encode(msg: Mapping[str, Any]) -> bytes:
    """Compact JSON bytes of one message (raises ValueError on NaN: use `num`/`nums` for such fields)."""
    return _DUMPS(msg).encode()


def num(x: float | None) -> float | None:
    """A JSON-safe float: non-finite -> None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def nums(a) -> list:
    """A JSON-safe list of floats (non-finite entries -> None)."""
    arr = np.asarray(a, dtype=float).ravel()
    if np.isfinite(arr).all():
        return arr.tolist()
    return [v if math.isfinite(v) else None for v in arr.tolist()]


# --- message builders ---------------------------------------------------------------------------------

def uwb_msg(r) -> dict:
    return {"t_ns": r.t_ns, "ranges_m": {k: num(v) for k, v in r.ranges_m.items()},
            "rssi_dbm": {k: num(v) for k, v in r.rssi_dbm.items()}, "seq": r.seq}


def baro_msg(b) -> dict:
    return {"t_ns": b.t_ns, "pressure_pa": num(b.pressure_pa), "temp_c": num(b.temp_c), "seq": b.seq}


def imu_msg(s) -> dict:
    return {"t_ns": s.t_ns, "acc_mps2": nums(s.acc_mps2),
            "gyro_radps": None if s.gyro_radps is None else nums(s.gyro_radps),
            "quat_wxyz": None if s.quat_wxyz is None else nums(s.quat_wxyz), "seq": s.seq}


def estimate_msg(e, age_ns: int | None) -> dict:
    return {"t_ns": int(e.t_ns), "method": e.method, "p_m": nums(e.p_m), "cov_m2": nums(e.cov_m2),
            "status": str(e.status), "reason": e.reason, "age_ms": None if age_ns is None else age_ns / 1e6}


# --- the 1 kHz topics: records straight to JSON bytes, or packed for the writer process ---------------
# Three messages every millisecond. Formatting a float as JSON text costs ~0.3 us, so the loop thread packs
# these records into binary (`pack_record`) and the writer process formats them (`packed_json`). Both
# paths write, with %-formatting, exactly the bytes `encode` writes for the message dict (json uses
# float.__repr__; non-finite -> null); the tests check this against robot_bridge's `to_message`.

def _json_floats(values) -> str:
    """A JSON array body of a sequence of Python floats."""
    text = ",".join(map(float.__repr__, values))
    if "n" in text:  # 'nan' or 'inf' (a finite float's repr has no 'n')
        return ",".join(float.__repr__(v) if math.isfinite(v) else "null" for v in values)
    return text


def _json_float(x) -> str:
    x = float(x)
    return float.__repr__(x) if math.isfinite(x) else "null"


_JSON_STRINGS: dict[str, str] = {}


def _json_str(s: str) -> str:
    out = _JSON_STRINGS.get(s)
    if out is None:
        out = json.dumps(s)
        if len(_JSON_STRINGS) < 1024:  # link names and reasons: a handful of distinct strings
            _JSON_STRINGS[s] = out
    return out


def _floats(a) -> list:
    return np.asarray(a, dtype=float).ravel().tolist()


def _joint_state_text(t_ns: int, q, dq, ddq) -> bytes:
    return ('{"t_ns":%d,"q_rad":[%s],"dq_radps":[%s],"ddq_radps2":%s}' % (
        t_ns, _json_floats(q), _json_floats(dq), "null" if ddq is None else "[" + _json_floats(ddq) + "]")).encode()


def _separation_text(t_ns: int, link: str, d, s_p, age_ms, v_r, t_s, s_s, z_d, v_a) -> bytes:
    f = _json_float
    return ('{"t_ns":%d,"distance_m":%s,"protective_distance_m":%s,"closest_link":%s,"input_age_ms":%s,'
            '"approach_speed_mps":%s,"stop_time_s":%s,"stop_distance_m":%s,"z_d_m":%s,'
            '"assumed_approach_speed_mps":%s}' % (
                t_ns, f(d), f(s_p), _json_str(link), f(age_ms), f(v_r), f(t_s), f(s_s), f(z_d), f(v_a))).encode()


def _scale_text(t_ns: int, scale, reason: str) -> bytes:
    return ('{"t_ns":%d,"scale":%s,"reason":%s}' % (t_ns, _json_float(scale), _json_str(reason))).encode()


def joint_state_json(js) -> bytes:
    """`/robot/joint_state` of a robot_bridge `JointState`."""
    dd = js.ddq_radps2
    return _joint_state_text(int(js.t_ns), _floats(js.q_rad), _floats(js.dq_radps), None if dd is None else _floats(dd))


def _separation_values(sep) -> tuple:
    return (sep.distance_m, sep.protective_distance_m, sep.input_age_ms, sep.approach_speed_mps, sep.stop_time_s,
            sep.stop_distance_m, sep.z_d_m, sep.assumed_approach_speed_mps)


def separation_json(sep) -> bytes:
    """`/safety/separation` of a robot_bridge `SeparationResult` (the fields of its `to_message`)."""
    return _separation_text(int(sep.t_ns), sep.closest_link, *_separation_values(sep))


def scale_json(dec) -> bytes:
    """`/safety/scale` of a robot_bridge `ScaleDecision`."""
    return _scale_text(int(dec.t_ns), dec.scale, dec.reason)


RECORD_JSON = {JOINT_STATE: joint_state_json, SEPARATION: separation_json, SCALE: scale_json}


def message_bytes(topic: str, msg) -> bytes:
    """The JSON bytes of what a stage emitted: bytes as they are, a dict encoded, a 1 kHz record formatted."""
    if isinstance(msg, bytes):
        return msg
    if isinstance(msg, dict):
        return encode(msg)
    return RECORD_JSON[topic](msg)


_JS_PACK = struct.Struct("<q21d")
_JS_PACK_NO_DDQ = struct.Struct("<q14d")
_SEP_PACK = struct.Struct("<q8d")
_SCALE_PACK = struct.Struct("<qd")


def pack_record(topic: str, rec) -> bytes | None:
    """A 1 kHz record as compact binary for the writer process (`packed_json` makes its JSON), or None
    when it has no packed form (another topic, an odd shape, a time outside int64): encode it then."""
    try:
        if topic == JOINT_STATE:
            q, dq, dd = rec.q_rad, rec.dq_radps, rec.ddq_radps2
            if q.shape != (7,) or dq.shape != (7,) or (dd is not None and dd.shape != (7,)):
                return None
            if dd is None:
                return _JS_PACK_NO_DDQ.pack(int(rec.t_ns), *q.tolist(), *dq.tolist())
            return _JS_PACK.pack(int(rec.t_ns), *q.tolist(), *dq.tolist(), *dd.tolist())
        if topic == SEPARATION:
            return _SEP_PACK.pack(int(rec.t_ns), *map(float, _separation_values(rec))) + rec.closest_link.encode()
        if topic == SCALE:
            return _SCALE_PACK.pack(int(rec.t_ns), float(rec.scale)) + rec.reason.encode()
    except (struct.error, TypeError, ValueError, AttributeError):
        return None
    return None


def packed_json(topic: str, payload: bytes) -> bytes:
    """The JSON bytes of a `pack_record` payload (in the writer process)."""
    if topic == JOINT_STATE:
        if len(payload) == _JS_PACK.size:
            v = _JS_PACK.unpack(payload)
            return _joint_state_text(v[0], v[1:8], v[8:15], v[15:22])
        v = _JS_PACK_NO_DDQ.unpack(payload)
        return _joint_state_text(v[0], v[1:8], v[8:15], None)
    if topic == SEPARATION:
        v = _SEP_PACK.unpack_from(payload)
        return _separation_text(v[0], payload[_SEP_PACK.size:].decode(), *v[1:])
    if topic == SCALE:
        t, scale = _SCALE_PACK.unpack_from(payload)
        return _scale_text(t, scale, payload[_SCALE_PACK.size:].decode())
    raise KeyError(f"no packed form for topic {topic!r}")


def log_gap_msg(t_ns: int, first_ns: int, last_ns: int, dropped: Mapping[str, int], buffer_bytes: int,
                spans: Mapping[str, tuple[int, int]] | None = None) -> dict:
    """`/runtime/log_gap`: at t_ns the recorder resumed after dropping log records logged from first_ns
    to last_ns (loop time, ns; both included), `dropped` of each topic; buffer_bytes is the bound that
    filled up. spans: per topic, the first and last log time of its dropped records: every record of that
    topic logged inside its span is missing. The envelope [first, last] is their union: a topic can have
    kept records inside it (a localizer tick's messages carry its request time and may be taken late)."""
    msg = {"t_ns": int(t_ns), "first_dropped_ns": int(first_ns), "last_dropped_ns": int(last_ns),
           "dropped": {k: int(v) for k, v in sorted(dropped.items())}, "dropped_total": int(sum(dropped.values())),
           "buffer_bytes": int(buffer_bytes)}
    if spans is not None:
        msg["spans_ns"] = {k: [int(a), int(b)] for k, (a, b) in sorted(spans.items())}
    return msg


def gap_topics_at(gap: Mapping[str, Any], t_ns: int) -> list[str]:
    """The topics a `/runtime/log_gap` says are missing at loop time t_ns (ns): those whose span holds it;
    a marker without spans (recordings before them) holds every dropped topic over its envelope."""
    spans = gap.get("spans_ns")
    if spans is None:
        inside = gap["first_dropped_ns"] <= t_ns <= gap["last_dropped_ns"]
        return sorted(gap["dropped"]) if inside else []
    return [tp for tp, (a, b) in spans.items() if a <= t_ns <= b]


def truth_msg(t) -> dict:
    return {"t_ns": t.t_ns, "p_m": nums(t.p_m)}


def integrity_msg(report) -> dict:
    """/localizer/integrity of an `integrity.IntegrityReport`: every check's status, statistic and limit; a
    check that widened the z variance while passing also gives `z_var_add_m2` and its `reason`."""
    return {"t_ns": report.t_ns, "status": str(report.status), "reason": report.reason,
            "checks": {c.name: _check_msg(c) for c in report.checks}}


def _check_msg(c) -> dict:
    msg = {"status": str(c.status), "value": num(c.value), "limit": num(c.limit), "unit": c.unit}
    if c.z_var_add_m2 > 0.0:
        msg.update(z_var_add_m2=num(c.z_var_add_m2), reason=c.reason)
    return msg


def source_status_msg(st) -> dict:
    return {"t_ns": st.t_ns, "sensor": st.sensor, "state": st.state, "detail": st.detail}


def source_status_from_msg(msg: Mapping[str, Any]):
    """The `firmware_io.records.SensorStatus` of a `/sensors/source_status` message."""
    from firmware_io.records import SensorStatus
    return SensorStatus(int(msg["t_ns"]), str(msg["sensor"]), str(msg["state"]), str(msg.get("detail", "")))


def raw_msg(rec) -> dict:
    return {"t_ns": rec.t_ns, "port": rec.port, "seq": rec.seq, "data_b64": base64.b64encode(rec.data).decode()}


def raw_from_msg(msg: Mapping[str, Any]):
    """The `firmware_io.capture.CaptureRecord` of a `/raw/<port>` message."""
    from firmware_io.capture import CaptureRecord
    return CaptureRecord(int(msg["t_ns"]), str(msg["port"]), int(msg["seq"]), base64.b64decode(msg["data_b64"]))


def sensor_topic(record) -> str | None:
    """The topic of a parsed firmware_io record (None for records that are not logged as sensors)."""
    from firmware_io.records import BaroSample, ImuSample, RangeFrame
    if isinstance(record, RangeFrame):
        return UWB
    if isinstance(record, BaroSample):
        return BARO_TAG if record.location == "tag" else BARO_BASE
    if isinstance(record, ImuSample):
        return IMU
    return None


def sensor_msg(topic: str, record) -> dict:
    if topic == UWB:
        return uwb_msg(record)
    if topic == IMU:
        return imu_msg(record)
    return baro_msg(record)


def record_from_msg(topic: str, msg: Mapping[str, Any]):
    """Inverse of `sensor_msg`: a firmware_io record (for recordings without raw bytes)."""
    from firmware_io.records import BaroSample, ImuSample, RangeFrame
    if topic == UWB:
        return RangeFrame(int(msg["t_ns"]), {k: float("nan") if v is None else v for k, v in msg["ranges_m"].items()},
                          {k: v for k, v in (msg.get("rssi_dbm") or {}).items() if v is not None}, msg.get("seq"))
    if topic == IMU:
        g, q = msg.get("gyro_radps"), msg.get("quat_wxyz")
        return ImuSample(int(msg["t_ns"]), tuple(msg["acc_mps2"]), None if g is None else tuple(g),
                         None if q is None else tuple(q), msg.get("seq"))
    return BaroSample(int(msg["t_ns"]), "tag" if topic == BARO_TAG else "base", msg["pressure_pa"], msg.get("temp_c"),
                      msg.get("seq"))


# --- JSON schemas ---------------------------------------------------------------------------------------

_N = {"type": ["number", "null"]}
_I = {"type": "integer"}
_S = {"type": "string"}


def _arr(n: int | None = None, nullable: bool = False) -> dict:
    s: dict = {"type": ["array", "null"] if nullable else "array", "items": _N}
    if n is not None:
        s["minItems"] = s["maxItems"] = n
    return s


def _obj(title: str, props: dict, required: tuple[str, ...] = ("t_ns",), description: str = "") -> dict:
    return {"title": title, "description": description, "type": "object", "properties": props,
            "required": list(required)}


_MAP = {"type": "object", "additionalProperties": _N}
SCHEMAS: dict[str, tuple[str, dict]] = {
    UWB: ("hrc.UwbRanges", _obj("hrc.UwbRanges", {"t_ns": _I, "ranges_m": _MAP, "rssi_dbm": _MAP, "seq": {"type": ["integer", "null"]}},
                                ("t_ns", "ranges_m"), "raw UWB ranges (m) per anchor id; t_ns receive time")),
    BARO_TAG: ("hrc.Barometer", _obj("hrc.Barometer", {"t_ns": _I, "pressure_pa": _N, "temp_c": _N, "seq": {"type": ["integer", "null"]}},
                                     ("t_ns", "pressure_pa"), "barometer sample: pressure Pa, temperature deg C")),
    IMU: ("hrc.Imu", _obj("hrc.Imu", {"t_ns": _I, "acc_mps2": _arr(3), "gyro_radps": _arr(3, True),
                                      "quat_wxyz": _arr(4, True), "seq": {"type": ["integer", "null"]}},
                          ("t_ns", "acc_mps2"), "IMU specific force m/s^2 (sensor frame), rate rad/s, attitude")),
    ESTIMATE: ("hrc.Estimate", _obj("hrc.Estimate", {"t_ns": _I, "method": _S, "p_m": _arr(3), "cov_m2": _arr(9),
                                                     "status": _S, "reason": _S, "age_ms": _N},
                                    ("t_ns", "method", "p_m", "cov_m2", "status"),
                                    "hand position (world, m) and covariance (m^2, row-major) at tick t_ns")),
    JOINT_STATE: ("hrc.JointState", _obj("hrc.JointState", {"t_ns": _I, "q_rad": _arr(7), "dq_radps": _arr(7),
                                                            "ddq_radps2": _arr(7, True)},
                                         ("t_ns", "q_rad", "dq_radps"), "Panda joint state from the robot port")),
    SEPARATION: ("hrc.Separation", _obj("hrc.Separation", {
        "t_ns": _I, "distance_m": _N, "protective_distance_m": _N, "closest_link": _S, "input_age_ms": _N,
        "approach_speed_mps": _N, "stop_time_s": _N, "stop_distance_m": _N, "z_d_m": _N,
        "assumed_approach_speed_mps": _N},
        ("t_ns", "distance_m", "protective_distance_m", "closest_link", "input_age_ms"),
        "hand-to-robot distance and ISO/TS 15066 protective distance S_p (m)")),
    SCALE: ("hrc.SpeedScale", _obj("hrc.SpeedScale", {"t_ns": _I, "scale": {"type": "number", "minimum": 0, "maximum": 1},
                                                      "reason": _S}, ("t_ns", "scale", "reason"),
                                   "the one speed scale (fraction of nominal speed) and the factor that set it")),
    TRUTH: ("hrc.Truth", _obj("hrc.Truth", {"t_ns": _I, "p_m": _arr(3)}, ("t_ns", "p_m"),
                              "simulator ground truth of the tag (world, m)")),
    STATUS: ("hrc.RuntimeStatus", _obj("hrc.RuntimeStatus", {
        "t_ns": _I, "sensors": {"type": "object"}, "hand_status": _S, "parse_errors": _I,
        "deadline_misses": {"type": "object"}, "late_ticks": {"type": "object"}},
        ("t_ns", "sensors", "hand_status"), "health: watchdog states, hand status given to the monitor, misses")),
    LOG_GAP: ("hrc.LogGap", _obj("hrc.LogGap", {
        "t_ns": _I, "first_dropped_ns": _I, "last_dropped_ns": _I,
        "dropped": {"type": "object", "additionalProperties": _I}, "dropped_total": _I, "buffer_bytes": _I,
        "spans_ns": {"type": "object", "additionalProperties": {"type": "array", "items": _I}}},
        ("t_ns", "first_dropped_ns", "last_dropped_ns", "dropped", "dropped_total"),
        "log records missing from the recording: dropped (per topic) between first and last_dropped_ns "
        "(loop time) while the writer was behind, each topic's own [first, last] in spans_ns; written at t_ns, "
        "when the recorder caught up")),
}
SCHEMAS[BARO_BASE] = SCHEMAS[BARO_TAG]
SCHEMAS[SCENE] = ("foxglove.SceneUpdate", SCENE_SCHEMA)
SCHEMAS[TF] = ("foxglove.FrameTransform", TF_SCHEMA)
SCHEMAS[INTEGRITY] = ("hrc.Integrity", _obj("hrc.Integrity", {
    "t_ns": _I, "status": _S, "reason": _S, "checks": {"type": "object"}}, ("t_ns", "status", "checks"),
    "the integrity monitor's checks at a localizer tick: per check status, statistic (value), limit, unit "
    "(and z_var_add_m2, reason when a passing check widened the z variance)"))
SCHEMAS[SOURCE_STATUS] = ("hrc.SourceStatus", _obj("hrc.SourceStatus", {
    "t_ns": _I, "sensor": _S, "state": _S, "detail": _S}, ("t_ns", "sensor", "state"),
    "a serial source's word about a device (connected / disconnected), as the localizer consumed it"))
RAW_SCHEMA = ("hrc.RawChunk", _obj("hrc.RawChunk", {"t_ns": _I, "port": _S, "seq": _I, "data_b64": _S},
                                   ("t_ns", "port", "seq", "data_b64"), "one read of device bytes, base64"))


def schema_for(topic: str) -> tuple[str, dict]:
    if topic.startswith(RAW_PREFIX):
        return RAW_SCHEMA
    if topic in SCHEMAS:
        return SCHEMAS[topic]
    raise KeyError(f"no schema for topic {topic!r}")
