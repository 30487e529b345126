"""Nothing is imported inside the loop: a module imported on first use stalls the tick that first uses it
(the innovation check's scipy import held a recorded run's second 20 Hz tick for 0.35-0.8 s). Each side is
built the way a run builds it, in a fresh interpreter, and then ticked; the modules imported while ticking
must be none. (No timing: the check is what `sys.modules` gained.)"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# the run's inputs, made in one process and handed to the localizer's as a run hands them to its child
MAKE_INPUTS = """
import pickle, sys
from hrc_localizer.runtime.inputs import RunOptions, inputs_for
method = sys.argv[3] if sys.argv[3] != "recommended" else None
inputs = inputs_for(RunOptions(scenario=sys.argv[1], method=method, duration_s=4.0, plot=False))
p = inputs.spec.runtime
pickle.dump((inputs.spec.to_metadata(), inputs.devices, p.localizer_phase_ns, p.localizer_period_ns),
            open(sys.argv[2], "wb"))
"""

# the localizer process's side: built as `localizer_process._child` builds it, then 60 ticks (3 s)
LOCALIZER_TICKS = """
import json, pickle, sys
metadata, devices, phase, period = pickle.load(open(sys.argv[1], "rb"))
from hrc_localizer.runtime import compose
from hrc_localizer.runtime.localizer_process import _Runner
from hrc_localizer.runtime.spec import RunSpec
spec = RunSpec.from_metadata(metadata)
runner = _Runner(devices, lambda emit: compose.build_localizer(spec, emit))
runner.start(0)
before = set(sys.modules)
for j in range(60):
    runner.tick(j, phase + j * period)
print(json.dumps(sorted(set(sys.modules) - before)))
"""

# the loop process's side: monitor, program and robot built as a run builds them (the localizer inline, as
# in a headless run), then 3 s of loop
LOOP_TICKS = """
import json, sys
from firmware_io.clock import ManualClock
from hrc_localizer.runtime import compose
from hrc_localizer.runtime.headless import _NoRecording
from hrc_localizer.runtime.inputs import RunOptions, inputs_for
from hrc_localizer.runtime.localizer_process import InlineLocalizer
from hrc_localizer.runtime.loop import CellLoop
from hrc_localizer.runtime.timing import SimulatedPacer
inputs = inputs_for(RunOptions(scenario=sys.argv[1], duration_s=3.0, plot=False))
spec, nothing = inputs.spec, _NoRecording()
parts = compose.build_monitor(spec, nothing.write)
localizer = InlineLocalizer(inputs.devices, lambda emit: compose.build_localizer(spec, emit))
clock = ManualClock(0)
robot = compose.build_robot(spec, parts, clock, inputs.joints)
loop = CellLoop(clock=clock, pacer=SimulatedPacer(clock), localizer=localizer, monitor=parts.stage, robot=robot,
                recorder=nothing, params=spec.runtime, duration_ns=inputs.duration_ns)
localizer.start(0)
before = set(sys.modules)
loop.run()
print(json.dumps(sorted(set(sys.modules) - before)))
"""


def _python(code: str, *args: str) -> str:
    done = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.parametrize("scenario, method", [("handover", "recommended"), ("dropout-near", "recommended"),
                                              ("task2", "wls"), ("lunge", "robust-ekf")])
def test_the_localizer_imports_nothing_while_it_ticks(tmp_path: Path, scenario, method):
    inputs = tmp_path / "inputs.pkl"
    _python(MAKE_INPUTS, scenario, str(inputs), method)
    assert json.loads(_python(LOCALIZER_TICKS, str(inputs)).splitlines()[-1]) == []


def test_the_loop_imports_nothing_while_it_ticks():
    assert json.loads(_python(LOOP_TICKS, "handover").splitlines()[-1]) == []


# scipy subpackages that each cost ~0.2 s to import and that the loop's side of a run does not need: a run
# starts its localizer process only after building its inputs, so they would delay every run's first tick
HEAVY_AT_START_UP = ("scipy.signal", "scipy.interpolate", "scipy.stats", "matplotlib")

LOOP_START_UP = """
import json, sys
from hrc_localizer.runtime import compose
from hrc_localizer.runtime.inputs import RunOptions, inputs_for
from firmware_io.clock import ManualClock
inputs = inputs_for(RunOptions(scenario=sys.argv[1], duration_s=3.0, plot=False))
parts = compose.build_monitor(inputs.spec, lambda *message: None)
compose.build_robot(inputs.spec, parts, ManualClock(0), inputs.joints)
print(json.dumps(sorted(set(sys.modules) & set(sys.argv[2:]))))
"""


@pytest.mark.parametrize("scenario", ["task2", "handover"])
def test_the_loops_start_up_imports_no_heavy_scipy_subpackage(scenario):
    assert json.loads(_python(LOOP_START_UP, scenario, *HEAVY_AT_START_UP).splitlines()[-1]) == []
