"""A simulated run is reproducible: the golden case (tests/runtime/golden.py: lunge, the recommended
estimator, 7 s) made twice in this process and once more in another process, with another hash seed
(set and dict orders of strings differ between processes unless something sorts them), gives the same
recording message by message: topic, log time, publish time and payload bytes (`compare_recordings`).
The second run in this process starts with every per-process cache warm (the Panda model, the nominal
cycle, the loaded ONNX model), the other process with none."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from hrc_localizer.runtime.compare import compare_recordings
from tests.runtime import golden

REPO = Path(__file__).resolve().parents[2]
OTHER_HASH_SEED = "12345"


def test_the_same_run_twice_in_one_process_is_identical(golden_rerun, tmp_path):
    again = golden.make(tmp_path / "again.mcap")
    diff = compare_recordings(golden_rerun, again)
    assert diff.identical and diff.compared > 20_000, diff.report()


def test_the_same_run_in_another_process_is_identical(golden_rerun, tmp_path):
    other = tmp_path / "other.mcap"
    env = {**os.environ, "PYTHONHASHSEED": OTHER_HASH_SEED}
    done = subprocess.run([sys.executable, "-m", "tests.runtime.golden", "--out", str(other)], cwd=REPO, env=env,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    diff = compare_recordings(golden_rerun, other)
    assert diff.identical and diff.compared > 20_000, diff.report()
