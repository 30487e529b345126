"""The uncertainty calibration in the run spec: recorded, read back, and older recordings still replayable."""
import dataclasses
import json

import pytest

from hrc_localizer.errors import InputError
from hrc_localizer.runtime.spec import RUN_SPEC_VERSION, SPEC_RECORD, RunSpec
from hrc_localizer.uncertainty import IDENTITY


@pytest.fixture(scope="module")
def spec():
    from hrc_localizer.runtime.inputs import RunOptions, inputs_for
    return inputs_for(RunOptions(scenario="lunge", seed=3, method="wls", duration_s=1.0, plot=False)).spec


def test_a_run_records_its_methods_shipped_calibration(spec):
    from hrc_localizer import methods
    shipped = methods.uncertainty(spec.estimator)
    assert spec.uncertainty == shipped and not shipped.is_identity and shipped.method == "wls"
    assert "uncertainty.toml sha256" in shipped.source


def test_round_trip(spec):
    back = RunSpec.from_metadata(spec.to_metadata())
    assert back.uncertainty == spec.uncertainty and back.version == RUN_SPEC_VERSION == 8
    assert back.to_json() == spec.to_json()


def test_a_version_1_recording_replays_uncalibrated(spec):
    meta = spec.to_metadata()
    d = json.loads(meta[SPEC_RECORD]["json"])
    del d["uncertainty"]
    d["version"] = 1
    meta[SPEC_RECORD] = {"version": "1", "json": json.dumps(d)}
    assert RunSpec.from_metadata(meta).uncertainty == IDENTITY


def test_recordings_before_version_3_replay_with_the_bare_nominal_velocity(spec):
    """What those runs passed the monitor (RuntimeParams.monitor_motion); version 3 records its choice."""
    assert spec.runtime.monitor_motion == "outlook" and RunSpec.from_metadata(spec.to_metadata()).runtime.monitor_motion == "outlook"
    for version in (1, 2):
        meta = spec.to_metadata()
        d = json.loads(meta[SPEC_RECORD]["json"])
        del d["runtime"]["monitor_motion"]
        d["version"] = version
        meta[SPEC_RECORD] = {"version": str(version), "json": json.dumps(d)}
        assert RunSpec.from_metadata(meta).runtime.monitor_motion == "nominal"


def test_recordings_before_version_4_replay_without_the_barometer_motion_check(spec):
    """The `baro_motion` integrity check did not run before version 4: a replay must not add it."""
    from hrc_localizer.integrity import IntegrityMonitor
    from hrc_localizer.cell import parse_cell
    assert spec.integrity.baro_motion.enabled
    for version in (1, 2, 3):
        meta = spec.to_metadata()
        d = json.loads(meta[SPEC_RECORD]["json"])
        del d["integrity"]["baro_motion"]
        del d["integrity"]["height_fit"]
        d["version"] = version
        meta[SPEC_RECORD] = {"version": str(version), "json": json.dumps(d)}
        old = RunSpec.from_metadata(meta)
        assert not old.integrity.baro_motion.enabled
        names = {c.name for c in IntegrityMonitor(parse_cell(old.cell_toml), old.integrity).checks}
        assert "baro_motion" not in names and "anchor_map" in names


def test_recordings_before_version_5_replay_without_the_height_fit_check(spec):
    """The `height_fit` integrity check did not run before version 5; version 4 ran `baro_motion`."""
    from hrc_localizer.integrity import IntegrityMonitor
    from hrc_localizer.cell import parse_cell
    assert spec.integrity.height_fit.enabled
    meta = spec.to_metadata()
    d = json.loads(meta[SPEC_RECORD]["json"])
    del d["integrity"]["height_fit"]
    d["version"] = 4
    meta[SPEC_RECORD] = {"version": "4", "json": json.dumps(d)}
    old = RunSpec.from_metadata(meta)
    names = {c.name for c in IntegrityMonitor(parse_cell(old.cell_toml), old.integrity).checks}
    assert "height_fit" not in names and "baro_motion" in names


def test_recordings_before_version_6_replay_without_the_z_widening(spec):
    """`height_fit` widened no z variance before version 6: a version-5 spec (no `widen_above_m`) replays
    with it off, and a version-6 spec keeps what it says."""
    assert spec.integrity.height_fit.widen_above_m == 0.3
    meta = spec.to_metadata()
    assert RunSpec.from_metadata(meta).integrity.height_fit.widen_above_m == 0.3
    d = json.loads(meta[SPEC_RECORD]["json"])
    del d["integrity"]["height_fit"]["widen_above_m"]
    d["version"] = 5
    meta[SPEC_RECORD] = {"version": "5", "json": json.dumps(d)}
    old = RunSpec.from_metadata(meta)
    assert old.integrity.height_fit.enabled and old.integrity.height_fit.widen_above_m is None


def test_recordings_before_version_7_replay_with_z_d_on_the_largest_axis(spec):
    """Z_d was sized on the covariance's largest axis before version 7: a version-6 spec (no `z_d_along`)
    replays that way, and a version-7 spec keeps what it says."""
    spec = dataclasses.replace(spec, monitor=dataclasses.replace(spec.monitor, z_d_along="normal"))
    meta = spec.to_metadata()
    assert RunSpec.from_metadata(meta).monitor.z_d_along == "normal"
    d = json.loads(meta[SPEC_RECORD]["json"])
    del d["monitor"]["z_d_along"]
    d["version"] = 6
    meta[SPEC_RECORD] = {"version": "6", "json": json.dumps(d)}
    assert RunSpec.from_metadata(meta).monitor.z_d_along == "largest_axis"


def test_unknown_version_and_bad_calibration_are_refused(spec):
    meta = spec.to_metadata()
    meta[SPEC_RECORD] = dict(meta[SPEC_RECORD], version=str(RUN_SPEC_VERSION + 1))
    with pytest.raises(InputError, match=f"version '{RUN_SPEC_VERSION + 1}'"):
        RunSpec.from_metadata(meta, source="x.mcap")
    meta = spec.to_metadata()
    d = json.loads(meta[SPEC_RECORD]["json"])
    d["uncertainty"]["floor_m"] = -1.0
    meta[SPEC_RECORD] = dict(meta[SPEC_RECORD], json=json.dumps(d))
    with pytest.raises(InputError, match="floor_m must be finite and >= 0"):
        RunSpec.from_metadata(meta, source="x.mcap")


def test_a_run_hands_the_monitor_the_calibrated_covariance_for_the_hands_status(tmp_path):
    """End to end through compose and the localizer stage: every estimate (what is recorded and what the
    monitor judges) carries factor^2 cov + floor^2 I of the status the monitor sees; lost ones keep theirs."""
    import numpy as np

    from hrc_localizer.runtime.headless import run_headless
    from hrc_localizer.runtime.inputs import RunOptions, inputs_for
    cal = tmp_path / "cal.toml"
    cal.write_text('format_version = 1\n[method."wls"]\nfactor = 2.0\nfloor_m = 0.1\n'
                   'degraded_factor = 3.0\ndegraded_floor_m = 0.5\n')
    traces = {}
    for name, choice in (("raw", "none"), ("cal", str(cal))):
        out: list = []
        run_headless(inputs_for(RunOptions(scenario="lunge", seed=3, method="wls", duration_s=2.0,
                                           plot=False, uncertainty=choice)), out)
        traces[name] = out[0]
    raw, cal_t = traces["raw"], traces["cal"]
    assert raw.est_status == cal_t.est_status
    pairs = {"ok": (2.0, 0.1), "degraded": (3.0, 0.5)}
    seen = set()
    for c_raw, c_cal, status in zip(raw.est_cov, cal_t.est_cov, raw.est_status):
        seen.add(status)
        if status == "lost":
            np.testing.assert_array_equal(c_cal, c_raw)
        else:
            f, b = pairs[status]
            np.testing.assert_allclose(c_cal, f * f * np.asarray(c_raw) + b * b * np.eye(3), rtol=1e-12)
    assert "ok" in seen  # (a lost hand keeping its covariance: tests/uncertainty/test_model.py)
