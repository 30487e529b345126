"""The localizer process: the same ticks as the inline stage, realtime-style polling without blocking, and
clear errors when the child fails or the simulated schedule is broken."""
from __future__ import annotations

import copy
import dataclasses
import time

import pytest

from hrc_localizer.runtime import compose
from hrc_localizer.runtime.localizer_process import InlineLocalizer, LocalizerError, LocalizerProcess
from hrc_localizer.runtime.inputs import RunOptions, scenario_inputs

PERIOD, PHASE = 50_000_000, 5_000_000
ZERO = ({"monitor": 0, "localizer": 0}, {"monitor": 0})


@pytest.fixture(scope="module")
def spec():
    """(RunSpec, devices) of task2's first second with wls."""
    inputs = scenario_inputs(RunOptions(scenario="task2", seed=1, method="wls", duration_s=1.0))
    return inputs.spec, inputs.devices


def _inline(spec):
    run_spec, devices = spec
    return InlineLocalizer(copy.deepcopy(devices), lambda emit: compose.build_localizer(run_spec, emit))


def _process(spec, schedule=None):
    run_spec, devices = spec
    return LocalizerProcess(run_spec, devices, schedule).wait_ready()


def test_realtime_style_polling_returns_the_inline_ticks(spec):
    inline, proc = _inline(spec), _process(spec)
    try:
        for j in range(5):
            now = j * PERIOD + PHASE
            inline.request(j, now, *ZERO)
            proc.request(j, now, *ZERO)
            res = None
            for _ in range(2000):  # polling, as the realtime loop does; not a timing assertion
                res = proc.result(block=False)
                if res is not None:
                    break
                time.sleep(0.005)
            assert res is not None and proc.pending == 0
            ref = inline.result()
            assert res.j == ref.j == j and res.t_ns == now
            assert res.messages == ref.messages
            assert res.hand.p_m.tolist() == ref.hand.p_m.tolist() and res.hand.status == ref.hand.status
    finally:
        proc.close()


def test_a_request_off_the_announced_schedule_is_an_error(spec):
    proc = _process(spec, schedule=(PERIOD, PHASE, 1_000_000_000))
    try:
        proc.request(0, PHASE, *ZERO)
        assert proc.result().j == 0
        with pytest.raises(LocalizerError, match="sent ahead"):
            proc.request(1, PERIOD + PHASE + 1_000_000, *ZERO)  # one millisecond late
    finally:
        proc.close()


def test_a_failing_child_reports_its_traceback(spec):
    run_spec, devices = spec
    bad = dataclasses.replace(run_spec, estimator=dataclasses.replace(run_spec.estimator, method="not-this-one"))
    proc = LocalizerProcess(bad, devices)
    try:
        with pytest.raises(LocalizerError, match="is not the one recorded"):
            proc.wait_ready()
    finally:
        proc.close()


def test_a_killed_child_is_an_internal_failure_not_bad_input(spec):
    import os
    import signal
    proc = _process(spec)
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc._proc.wait()
        with pytest.raises(LocalizerError, match="localizer process is gone .exit code -9.*internal failure"):
            proc.request(0, PHASE, *ZERO)
    finally:
        proc.close()
