"""Scenario and parameter data files (scenarios/data/*.toml) and keyword overrides.

An override is a keyword whose name is the key path joined by double underscores:
`uwb__los_sigma_m=0.05` sets [uwb] los_sigma_m of sensors.toml, `uwb__nlos__metal__median_m=1.0` a nested
key, `duration_s=30` or `worker__facing_deg=10` a key of the scenario file. Unknown paths are refused.

A scenario file may name a `base` data file (`base = "shared-cell"`): the scenario is that file with the
scenario's own keys and tables merged over it (the near-field scenarios share their cell, robot and worker).
"""
from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any, Mapping

SCENARIO_KINDS = ("worker", "arm", "nearfield")
SENSOR_SECTIONS = ("timing", "uwb", "baro", "imu", "radio")
_NOT_SCENARIOS = {"sensors", "body", "world", "paper-lab", "shared-cell", "campaign"}


DATA_DIR = Path(__file__).resolve().parent / "data"


def _data_dir() -> Path:
    return DATA_DIR


def load_data(name: str) -> dict[str, Any]:
    """Parse scenarios/data/<name>.toml."""
    entry = _data_dir() / f"{name}.toml"
    if not entry.is_file():
        raise FileNotFoundError(f"scenarios/data/{name}.toml")
    return tomllib.loads(entry.read_text(encoding="utf-8"))


def list_scenarios() -> list[str]:
    """Names of the scenario files (the data files that declare a `kind`), sorted."""
    names = []
    for entry in _data_dir().iterdir():
        if entry.name.endswith(".toml") and entry.name[:-5] not in _NOT_SCENARIOS:
            doc = tomllib.loads(entry.read_text(encoding="utf-8"))
            if doc.get("kind") in SCENARIO_KINDS:
                names.append(entry.name[:-5])
    return sorted(names)


def load_scenario(name: str) -> dict[str, Any]:
    """The scenario file `name`; ValueError (naming the known ones) for an unknown scenario."""
    entry = _data_dir() / f"{name}.toml"
    doc = load_data(name) if name not in _NOT_SCENARIOS and entry.is_file() else {}
    if doc.get("kind") not in SCENARIO_KINDS:
        raise ValueError(f"unknown scenario {name!r} (known: {', '.join(list_scenarios())})")
    base = doc.pop("base", None)
    return doc if base is None else deep_merge(load_data(str(base)), doc, new_keys=True)


def deep_merge(base: Mapping[str, Any], extra: Mapping[str, Any], new_keys: bool = False) -> dict[str, Any]:
    """A copy of `base` with the tables of `extra` merged in (extra wins). Keys of `extra` must exist in
    `base` unless `new_keys`."""
    out = copy.deepcopy(dict(base))
    for k, v in extra.items():
        if k not in out:
            if not new_keys:
                raise ValueError(f"unknown parameter {k!r} (known: {', '.join(sorted(out))})")
            out[k] = copy.deepcopy(v)
            continue
        merge = isinstance(v, Mapping) and isinstance(out[k], Mapping)
        out[k] = deep_merge(out[k], v, new_keys) if merge else v
    return out


def resolve(scenario: Mapping[str, Any], overrides: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(scenario, sensor parameters) after the scenario's own [sensors] tables and the keyword overrides."""
    scn = copy.deepcopy(dict(scenario))
    sensors = deep_merge(load_data("sensors"), scn.pop("sensors", {}))
    for key, value in overrides.items():
        path = key.split("__")
        target = sensors if path[0] in SENSOR_SECTIONS else scn
        node = target
        for part in path[:-1]:
            if not isinstance(node.get(part), dict):
                raise ValueError(f"unknown override {key!r}: no table {part!r}")
            node = node[part]
        if path[-1] not in node:
            raise ValueError(f"unknown override {key!r} (known here: {', '.join(sorted(node))})")
        node[path[-1]] = value
    return scn, sensors
