"""Transport latency (issue 11 finding 9): a device's `latency_s` is not in the host receive time, so the
monitor adds the largest latency of the devices feeding the hand to the hand's age (Z_d grows by v_h times
it) and to the reaction time of S_p."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firmware_io.config import ConfigError, DeviceConfig
from hrc_localizer.cell import parse_cell
from hrc_localizer.runtime.inputs import sensing_latency_s

SHORT_S = 3.0  # the lunge's first seconds: the worker stands still, the monitor judges every tick


def _device(name="tag", protocol="tag", **kw) -> DeviceConfig:
    return DeviceConfig(name=name, port="/dev/ttyUSB0", baud=921_600, protocol=protocol, **kw)


def test_the_largest_latency_of_the_hand_streams_counts():
    base_baro = _device("base", "ms5611", location="base", latency_s=0.5)  # the reference barometer: not the hand
    assert sensing_latency_s([base_baro, _device(latency_s=0.03), _device("imu", "jy901", latency_s=0.05)]) == 0.05
    assert sensing_latency_s([base_baro]) == 0.0
    assert sensing_latency_s([_device()]) == pytest.approx(0.020)  # the documented default


@pytest.mark.parametrize("bad", [-0.01, 1.5, "fast", float("nan")])
def test_an_impossible_latency_is_refused(bad):
    with pytest.raises(ConfigError, match="latency_s"):
        _device(latency_s=bad)


def test_latency_survives_the_cell_file():
    from tests.safety.conftest import lunge_world
    cell, _ = lunge_world()
    with_dev = dataclasses.replace(cell, devices=(_device(latency_s=0.045),))
    assert parse_cell(with_dev.to_toml()).devices[0].latency_s == 0.045


def _run(cell, records):
    from hrc_localizer.runtime.headless import run_headless
    from hrc_localizer.runtime.inputs import RunOptions, records_inputs
    traces: list = []
    inputs = records_inputs(RunOptions(scenario=None), cell, list(records), "latency")
    run_headless(inputs, trace_out=traces)
    return inputs.spec, traces[0]


def test_a_slow_device_grows_z_d_and_the_reaction_time():
    from tests.safety.conftest import lunge_world
    cell, records = lunge_world()
    records = [r for r in records if r.t_ns < SHORT_S * 1e9]
    spec0, fast = _run(cell, records)
    spec1, slow = _run(dataclasses.replace(cell, devices=(_device(latency_s=0.1),)), records)
    assert spec0.ssm.sensing_latency_s == 0.0 and spec1.ssm.sensing_latency_s == 0.1
    assert spec1.ssm.t_react_s == pytest.approx(spec0.ssm.t_react_s + 0.1)
    z0, z1 = np.asarray(fast.sep_zd, float), np.asarray(slow.sep_zd, float)
    both = np.isfinite(z0) & np.isfinite(z1)
    assert both.sum() > 1000
    # same estimates (latency does not touch the localizer), Z_d larger by v_h * 0.1 s at every judged tick
    np.testing.assert_allclose(z1[both] - z0[both], spec1.ssm.v_h_mps * 0.1, atol=1e-9)
