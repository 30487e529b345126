"""What made a recording: the run spec's metadata records plus `build` (package and library versions,
model sha256s, the sha256 of the sources), so a recording says what produced it and replay can tell a code
change from a reproducibility problem."""
from __future__ import annotations

import json
import platform
from pathlib import Path

import numpy as np

from hrc_localizer.runtime.spec import RunSpec


def build_metadata(spec: RunSpec) -> dict[str, dict[str, str]]:
    """The recording's metadata: the spec's records (`cell`, `run_spec`) and `build` (package and library
    versions, model sha256s, the sha256 of the sources)."""
    from hrc_localizer import __version__
    e = spec.estimator
    models = {e.model_kind: e.model_sha256} if e.model_sha256 else {}
    build = {"package": "hrc-localizer", "version": __version__, "python": platform.python_version(),
             "numpy": np.__version__, "models": json.dumps(models, sort_keys=True), "source_sha256": source_sha256()}
    for kind, sha in models.items():
        build[f"model_sha256.{kind}"] = sha
    return {**spec.to_metadata(), "build": build}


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
