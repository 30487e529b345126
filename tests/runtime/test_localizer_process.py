"""The localizer process: the same ticks as the inline stage, realtime-style polling without blocking, and
clear errors when the child fails or the simulated schedule is broken."""
from __future__ import annotations

import copy
import time

import pytest

import scenarios
from hrc_localizer.cell import load_cell
from hrc_localizer.runtime.devices import SimulatedDevices
from hrc_localizer.runtime.localizer_process import InlineLocalizer, LocalizerError, LocalizerProcess
from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.session import _device_dict, build_localizer, scenario_cell
from hrc_localizer.scenario_bridge import to_cell_spec

PERIOD, PHASE = 50_000_000, 5_000_000
ZERO = ({"monitor": 0, "localizer": 0}, {"monitor": 0})


@pytest.fixture(scope="module")
def spec():
    sim = scenarios.simulate("task2", 1, to_cell_spec(load_cell(scenarios.default_cell_path())), duration_s=1.0)
    cell_text, cell = scenario_cell(None, dict(sim.calibrated_offsets_m), sim.calibration_sd_m, sim.range_sd_m)
    devices = SimulatedDevices(sim.records, cell.anchor_ids)
    config = {"method_arg": "wls", "estimator": "wls", "model": None,
              "devices": [_device_dict(c) for c in devices.configs]}
    return cell_text, config, RuntimeParams(), devices, cell


def _inline(spec):
    _text, config, params, devices, cell = spec
    return InlineLocalizer(copy.deepcopy(devices), lambda emit: build_localizer(cell, config, emit, params))


def _process(spec, schedule=None):
    cell_text, config, params, devices, _cell = spec
    return LocalizerProcess((cell_text, config, params, devices), schedule).wait_ready()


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
    cell_text, config, params, devices, _cell = spec
    bad = dict(config, estimator="not-this-one")
    proc = LocalizerProcess((cell_text, bad, params, devices))
    try:
        with pytest.raises(LocalizerError, match="differs from the recorded"):
            proc.wait_ready()
    finally:
        proc.close()
