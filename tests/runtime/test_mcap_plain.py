"""A recording is readable with the plain `mcap` reader and `json` alone (no code of this package)."""
from __future__ import annotations

import json
import tomllib

from mcap.reader import make_reader

CONTRACT = {
    "/sensors/uwb": ["t_ns", "ranges_m"], "/sensors/baro_tag": ["t_ns", "pressure_pa", "temp_c"],
    "/sensors/baro_base": ["t_ns", "pressure_pa", "temp_c"], "/sensors/imu": ["t_ns", "acc_mps2", "gyro_radps"],
    "/localizer/estimate": ["t_ns", "method", "p_m", "cov_m2", "status"],
    "/robot/joint_state": ["t_ns", "q_rad", "dq_radps"],
    "/safety/separation": ["t_ns", "distance_m", "protective_distance_m", "closest_link", "input_age_ms"],
    "/safety/scale": ["t_ns", "scale", "reason"], "/truth/hand": ["t_ns", "p_m"],
}


def _read(path):
    with open(path, "rb") as f:
        r = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
    with open(path, "rb") as f:
        r = make_reader(f)
        msgs = [(s, ch, m) for s, ch, m in r.iter_messages(log_time_order=False)]
    return meta, msgs


def test_contract_topics_fields_and_encodings(task2_run):
    rec, _ = task2_run
    _meta, msgs = _read(rec)
    first: dict[str, dict] = {}
    for schema, ch, m in msgs:
        assert ch.message_encoding == "json"
        assert schema is not None and schema.encoding == "jsonschema"
        json.loads(schema.data)  # the schema itself is valid JSON
        first.setdefault(ch.topic, json.loads(m.data))
    for topic, fields in CONTRACT.items():
        assert topic in first, topic
        assert all(k in first[topic] for k in fields), (topic, first[topic])
    est = first["/localizer/estimate"]
    assert len(est["p_m"]) == 3 and len(est["cov_m2"]) == 9
    js = first["/robot/joint_state"]
    assert len(js["q_rad"]) == 7 and len(js["dq_radps"]) == 7
    assert 0.0 <= first["/safety/scale"]["scale"] <= 1.0
    assert {"/viz/scene", "/viz/tf", "/raw/tag", "/raw/base", "/runtime/status"} <= set(first)
    schemas = {ch.topic: s.name for s, ch, _ in msgs}
    assert schemas["/viz/scene"] == "foxglove.SceneUpdate" and schemas["/viz/tf"] == "foxglove.FrameTransform"


def test_metadata_cell_build_run_spec(task2_run):
    rec, _ = task2_run
    meta, _ = _read(rec)
    assert {"cell", "build", "run_spec"} <= set(meta)
    cell = tomllib.loads(meta["cell"]["toml"])
    assert set(cell["anchors"]) == {"A", "B", "C", "D"}
    assert "base_position_m" in cell["robot"] and "base_rpy_deg" in cell["robot"]
    assert meta["build"]["version"]
    models = json.loads(meta["build"]["models"])
    spec = json.loads(meta["run_spec"]["json"])
    assert meta["run_spec"]["version"] == "8" and spec["scenario"] == "task2" and spec["seed"] == 1
    if spec["estimator"]["model_path"]:  # a learned model in use: its sha256 and ONNX Runtime's version
        assert models and all(len(v) == 64 for v in models.values())
        from importlib import metadata
        assert meta["build"]["onnxruntime"] == metadata.version("onnxruntime")


def test_times_follow_consumption_order(task2_run):
    """log_time (consumption) never goes back in file order; a sensor's source time is never after it."""
    rec, _ = task2_run
    _meta, msgs = _read(rec)
    last = -1
    for _s, ch, m in msgs:
        assert m.log_time >= last
        last = m.log_time
        if ch.topic.startswith(("/sensors/", "/raw/")):
            assert m.publish_time <= m.log_time


def test_monitor_and_localizer_rates(task2_run):
    rec, _ = task2_run
    _meta, msgs = _read(rec)
    t_scale = [m.log_time for _s, ch, m in msgs if ch.topic == "/safety/scale"]
    t_est = [m.log_time for _s, ch, m in msgs if ch.topic == "/localizer/estimate"]
    assert len(t_scale) == 8000 and len(t_est) == 160
    assert {b - a for a, b in zip(t_scale, t_scale[1:])} == {1_000_000}
    assert {b - a for a, b in zip(t_est, t_est[1:])} == {50_000_000}
