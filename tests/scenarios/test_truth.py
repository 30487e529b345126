import numpy as np

from firmware_io.records import RangeFrame, TruthSample


def test_truth_records_match_the_truth_arrays(run):
    r = run("task2", 1)
    rec = [x for x in r.records if isinstance(x, TruthSample)]
    assert np.array_equal([x.t_ns for x in rec], r.truth[0])
    assert np.allclose([x.p_m for x in rec], r.truth[1])


def test_clean_los_ranges_are_truth_plus_offset_plus_noise(run):
    r = run("task1", 1)
    lab = r.ranges
    offsets = np.array([r.range_offsets_m[a] for a in lab.anchor_ids])
    clean = lab.los & ~lab.outlier & np.isfinite(lab.measured_m)
    resid = (lab.measured_m - lab.true_range_m - offsets)[clean]
    assert abs(np.std(resid) - r.range_sd_m) < 0.01
    assert np.all(np.abs(resid) < 6 * r.range_sd_m)
    # the true ranges are the distances from the anchors to the truth position
    anchors = r.cell.anchor_array()
    d = np.linalg.norm(r.truth[1][:, None, :] - anchors[None], axis=-1)
    assert np.allclose(d[: len(lab.true_range_m)], lab.true_range_m, atol=0.01)  # within timestamp jitter


def test_nlos_ranges_are_longer_than_los_ones(run):
    r = run("task1", 1)
    lab = r.ranges
    offsets = np.array([r.range_offsets_m[a] for a in lab.anchor_ids])
    err = lab.measured_m - lab.true_range_m - offsets
    ok = np.isfinite(err) & ~lab.outlier
    assert np.median(err[ok & ~lab.los]) > np.median(err[ok & lab.los]) + 0.05


def test_range_frames_carry_the_labelled_measurements(run):
    r = run("task3", 1)
    frames = [x for x in r.records if isinstance(x, RangeFrame)]
    by_t = {f.t_ns: f for f in frames}
    lab = r.ranges
    for i in range(0, len(lab.t_ns), 97):
        f = by_t.get(int(lab.t_ns[i]))
        expected = {a: v for a, v in zip(lab.anchor_ids, lab.measured_m[i]) if np.isfinite(v)}
        if f is None:
            assert not expected
        else:
            assert dict(f.ranges_m) == expected
