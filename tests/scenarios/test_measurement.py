import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scenarios import config
from scenarios.measurement import _first_order_filter, ar1, barometers, imu, uwb_ranges
from scenarios.world import BODY, FURNITURE, LOS, METAL

PARAMS = config.load_data("sensors")


def _uwb(**changes):
    p = dict(PARAMS["uwb"])
    p.update(changes)
    return p


@pytest.mark.parametrize("seed", range(20))
def test_the_ar1_filter_is_scipys_lfilter_to_the_last_bit(seed):
    from scipy.signal import lfilter  # (the reference; the simulator does not import scipy.signal)

    rng = np.random.default_rng(seed)
    x = rng.standard_normal((int(rng.integers(1, 3000)), int(rng.integers(1, 9))))
    phi = float(np.exp(-rng.uniform(0.001, 0.1) / rng.uniform(0.01, 10.0)))
    gain = np.sqrt(1.0 - phi ** 2)
    assert np.array_equal(_first_order_filter(x, phi, gain), lfilter([gain], [1.0, -phi], x, axis=0))


def test_ar1_is_stationary_with_unit_variance_and_its_time_constant():
    z = ar1(np.random.default_rng(3), 200_000, 2, 0.05, 1.0)
    assert np.std(z, axis=0) == pytest.approx([1.0, 1.0], abs=0.05)
    lag = int(round(1.0 / 0.05))  # the autocorrelation at one time constant is 1/e
    assert np.corrcoef(z[:-lag, 0], z[lag:, 0])[0, 1] == pytest.approx(np.exp(-1.0), abs=0.05)


def test_los_noise_sd_matches_the_parameter():
    rng = np.random.default_rng(0)
    T, K = 20000, 4
    t = np.arange(T) * 0.05
    true = np.full((T, K), 4.0)
    m = uwb_ranges(rng, t, true, np.full((T, K), LOS), _uwb(outlier_prob=0.0, dropout_los=0.0, burst_rate_per_min=0.0))
    resid = m.measured_m - true - m.offset_m
    assert abs(np.std(resid) - PARAMS["uwb"]["los_sigma_m"]) < 0.004
    assert abs(np.mean(resid)) < 0.003
    # the 1 mm resolution of Table I
    assert np.allclose(np.round(m.measured_m * 1000), m.measured_m * 1000, atol=1e-6)


def test_nlos_bias_is_positive_heavy_tailed_and_ordered_by_obstacle():
    rng = np.random.default_rng(1)
    T = 30000
    t = np.arange(T) * 0.05
    kinds = np.array([BODY, FURNITURE, METAL, LOS])
    m = uwb_ranges(rng, t, np.full((T, 4), 4.0), np.broadcast_to(kinds, (T, 4)), _uwb())
    bias = m.nlos_bias_m
    assert np.all(bias[:, :3] > 0) and np.all(bias[:, 3] == 0)
    med = np.median(bias[:, :3], axis=0)
    for j, name in enumerate(("body", "furniture", "metal")):
        model = PARAMS["uwb"]["nlos"][name]
        assert abs(med[j] - model["median_m"]) < 0.25 * model["median_m"]
        assert np.percentile(bias[:, j], 95) > 2.5 * med[j]       # heavy tail
        assert bias[:, j].max() <= model["max_m"] + 1e-12
    assert med[0] < med[2]
    assert np.percentile(bias[:, 2], 99) > 2.0                     # metal: a tail of metres


def test_offsets_outliers_and_dropouts_at_their_rates():
    rng = np.random.default_rng(2)
    T = 40000
    m = uwb_ranges(rng, np.arange(T) * 0.05, np.full((T, 4), 4.0), np.full((T, 4), LOS), _uwb(burst_rate_per_min=0.0))
    p = PARAMS["uwb"]
    assert np.all((m.offset_m >= p["offset_min_m"]) & (m.offset_m <= p["offset_max_m"]))
    assert abs(m.outlier.mean() - p["outlier_prob"]) < 0.001
    assert abs(m.dropped.mean() - p["dropout_los"]) < 0.001
    absurd = m.measured_m[m.outlier]
    assert np.all((absurd < 0) | (absurd >= p["outlier_far_min_m"]))


def test_round_robin_reports_one_anchor_per_frame_in_turn():
    rng = np.random.default_rng(3)
    T = 40
    m = uwb_ranges(rng, np.arange(T) * 0.05, np.full((T, 4), 4.0), np.full((T, 4), LOS), _uwb(mode="round_robin"))
    assert np.all(m.scheduled.sum(axis=1) == 1)
    assert np.array_equal(np.argmax(m.scheduled, axis=1), np.arange(T) % 4)


def test_pressure_drift_is_common_and_cancels_in_the_difference():
    rng = np.random.default_rng(4)
    t = np.arange(0, 600, 0.05)
    p = dict(PARAMS["baro"], step_rate_per_min=3.0)
    b = barometers(rng, t, np.full(len(t), 1.914), 1.914, p)
    diff = b.tag_pa - b.base_pa
    # the drift moves each barometer by many Pa, the difference only by the two noises (plus a constant)
    assert np.ptp(b.base_pa) > 8 * p["noise_pa"]
    assert abs(np.std(diff) - np.sqrt(2 * p["noise_pa"] ** 2 + 1 / 6)) < 0.15  # noise + 1 Pa quantisation
    assert np.allclose(b.tag_pa, np.round(b.tag_pa))  # 0.01 mbar steps


def test_pressure_falls_with_height_by_about_12_pa_per_metre():
    rng = np.random.default_rng(5)
    t = np.arange(0, 60, 0.05)
    p = dict(PARAMS["baro"], drift_sd_pa=0.0, trend_sd_pa_per_min=0.0, step_rate_per_min=0.0)
    low = barometers(rng, t, np.full(len(t), 0.3), None, p).tag_pa.mean()
    high = barometers(rng, t, np.full(len(t), 2.3), None, p).tag_pa.mean()
    assert 22.0 < low - high < 25.0


def test_imu_at_rest_measures_gravity_in_the_sensor_frame():
    rng = np.random.default_rng(6)
    T = 2000
    t = np.arange(T) * 0.05
    tilt = Rotation.from_euler("x", np.full((T, 1), 30.0), degrees=True)
    m = imu(rng, t, np.zeros((T, 3)), tilt, np.zeros((T, 3)), PARAMS["imu"])
    g = PARAMS["imu"]["gravity_mps2"]
    expected = tilt.inv().apply([0.0, 0.0, g])
    assert np.allclose(m.acc_mps2.mean(axis=0) - m.acc_bias_mps2, expected[0], atol=0.01)
    assert np.all(np.abs(m.acc_bias_mps2) <= PARAMS["imu"]["acc_bias_max_g"] * g)
    assert np.allclose(m.gyro_radps.mean(axis=0), m.gyro_bias_radps, atol=2e-3)
    assert np.allclose(np.linalg.norm(m.quat_wxyz, axis=1), 1.0, atol=1e-3)


# --- scripted faults: NLOS bursts, anchor outages, the tag's silence, tag barometer drift --------------------

def _faults(**uwb):
    return {**PARAMS["uwb"], **uwb}


def test_an_anchor_outage_loses_that_anchor_only_in_its_window():
    T, t = 400, np.arange(400) * 0.05
    p = _faults(anchor_outages=[{"anchor": "B", "start_s": 5.0, "duration_s": 3.0}], dropout_los=0.0,
                burst_rate_per_min=0.0)
    m = uwb_ranges(np.random.default_rng(0), t, np.full((T, 3), 4.0), np.full((T, 3), LOS), p, anchor_ids=("A", "B", "C"))
    out = (t >= 5.0) & (t < 8.0)
    assert np.all(np.isnan(m.measured_m[out, 1])) and np.all(m.dropped[out, 1])
    assert not np.isnan(m.measured_m[~out, 1]).any()
    assert not np.isnan(m.measured_m[:, [0, 2]]).any()
    # an integer names the anchor at that index, modulo the number of anchors (a drawn fault needs no cell)
    from scenarios.measurement import anchor_outage_mask
    by_index = anchor_outage_mask(t, ("A", "B", "C"), [{"anchor": 7, "start_s": 5.0, "duration_s": 3.0}])
    assert np.array_equal(by_index[:, 1], out) and not by_index[:, [0, 2]].any()


def test_an_nlos_burst_makes_a_clear_path_nlos_with_its_material_model():
    T, t = 400, np.arange(400) * 0.05
    p = _faults(nlos_bursts=[{"anchor": "A", "start_s": 2.0, "duration_s": 4.0, "material": "metal"}])
    m = uwb_ranges(np.random.default_rng(1), t, np.full((T, 2), 4.0), np.full((T, 2), LOS), p, anchor_ids=("A", "B"))
    on = (t >= 2.0) & (t < 6.0)
    assert np.all(m.kind[on, 0] == METAL) and np.all(m.kind[~on, 0] == LOS) and np.all(m.kind[:, 1] == LOS)
    assert np.all(m.nlos_bias_m[on, 0] > 0) and np.all(m.nlos_bias_m[~on, 0] == 0)
    # a burst never makes a worse obstacle milder
    body = uwb_ranges(np.random.default_rng(1), t, np.full((T, 2), 4.0), np.full((T, 2), METAL),
                      _faults(nlos_bursts=[{"anchor": "A", "start_s": 0.0, "duration_s": 20.0, "material": "body"}]),
                      anchor_ids=("A", "B"))
    assert np.all(body.kind == METAL)


def test_bad_fault_windows_are_named():
    t, true, kind = np.arange(10) * 0.05, np.full((10, 2), 4.0), np.zeros((10, 2), int)
    import pytest
    with pytest.raises(ValueError, match="uwb.anchor_outages: unknown anchor 'Z'"):
        uwb_ranges(np.random.default_rng(0), t, true, kind,
                   _faults(anchor_outages=[{"anchor": "Z", "start_s": 0, "duration_s": 1}]), anchor_ids=("A", "B"))
    with pytest.raises(ValueError, match="uwb.nlos_bursts: each window needs"):
        uwb_ranges(np.random.default_rng(0), t, true, kind, _faults(nlos_bursts=[{"anchor": "A"}]), anchor_ids=("A", "B"))
    with pytest.raises(ValueError, match="unknown material"):
        uwb_ranges(np.random.default_rng(0), t, true, kind,
                   _faults(nlos_bursts=[{"anchor": "A", "start_s": 0, "duration_s": 1, "material": "glass"}]),
                   anchor_ids=("A", "B"))


def test_the_tag_barometer_alone_drifts_linearly():
    t = np.arange(1200) * 0.05
    z = np.full(1200, 1.0)
    calm = barometers(np.random.default_rng(4), t, z, 1.914, {**PARAMS["baro"], "resolution_pa": 0.0})
    drifting = barometers(np.random.default_rng(4), t, z, 1.914,
                          {**PARAMS["baro"], "resolution_pa": 0.0, "tag_drift_pa_per_min": 6.0})
    assert np.allclose(drifting.tag_pa - calm.tag_pa, 6.0 * t / 60.0)
    assert np.array_equal(drifting.base_pa, calm.base_pa)


def test_a_silent_tag_sends_no_ranges_imu_or_tag_barometer():
    import scenarios
    from firmware_io.records import BaroSample, ImuSample, RangeFrame
    from hrc_localizer.scenario_bridge import paper_cell_spec

    cell = paper_cell_spec()
    r = scenarios.simulate("task2", 3, cell, duration_s=6.0, radio__silent=[{"start_s": 2.0, "duration_s": 0.5}])
    quiet = scenarios.simulate("task2", 3, cell, duration_s=6.0)
    for kind in (RangeFrame, ImuSample, BaroSample):
        def times(run):
            return np.array([x.t_ns / 1e9 for x in run.records
                             if isinstance(x, kind) and getattr(x, "location", "tag") == "tag"])
        ts, tq = times(r), times(quiet)
        assert not np.any((ts > 2.01) & (ts < 2.49)) and np.any((tq > 2.01) & (tq < 2.49))
    seqs = [x.seq for x in r.records if isinstance(x, ImuSample)]
    assert max(np.diff(seqs)) == 11               # the lost frames leave a gap in the sequence numbers
    assert sum(isinstance(x, BaroSample) and x.location == "base" for x in r.records) == \
        sum(isinstance(x, BaroSample) and x.location == "base" for x in quiet.records)
    # everything outside the window (widened by the 0.5 ms stamping jitter) is the quiet run's
    keep = [repr(x) for x in quiet.records if not (1.99 <= x.t_ns / 1e9 < 2.51)]
    assert keep == [repr(x) for x in r.records if not (1.99 <= x.t_ns / 1e9 < 2.51)]
