"""The benchmark's own metric code agrees with hrc_localizer.evaluate on fixtures; Wilcoxon on a known case."""
import math

import numpy as np
import pytest

from hrc_localizer.benchmark import metrics as bm
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.evaluate import Track, interpolate_truth, metrics


def _fixture(seed=0, n=400):
    rng = np.random.default_rng(seed)
    truth_t = np.arange(0, 20_000_000_000, 10_000_000, dtype=np.int64)             # 100 Hz, 20 s
    truth_t = np.delete(truth_t, np.arange(700, 760))                               # a 0.6 s mocap dropout
    truth_p = np.stack([np.sin(truth_t / 1e9), np.cos(truth_t / 7e8), 1 + 0.1 * truth_t / 1e9], axis=1)
    est_t = np.arange(-200_000_000, 20_300_000_000, 50_000_000, dtype=np.int64)[:n] + 3_000_000  # off-grid
    p_true = np.stack([np.interp(est_t, truth_t, truth_p[:, k]) for k in range(3)], axis=1)
    p = p_true + rng.standard_t(3, size=(len(est_t), 3)) * 0.08
    p[::37] = np.nan                                                                 # ticks without a fix
    sd = rng.uniform(0.03, 0.2, size=(len(est_t), 3))
    cov = np.array([np.diag(s ** 2) for s in sd])
    cov[:, 0, 1] = cov[:, 1, 0] = 0.3 * sd[:, 0] * sd[:, 1]
    ests = [Estimate(int(t), pi, ci, Status.OK, "fix") for t, pi, ci in zip(est_t, p, cov)]
    return ests, truth_t, truth_p


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_summary_matches_evaluate(seed):
    ests, tt, tp = _fixture(seed)
    track = Track.from_estimates(ests)
    ref = metrics(track, tt, tp)
    err, ok = bm.scored_errors(track.t_ns, track.p_m, tt, tp)
    mine = bm.summary(err, bm.mahalanobis2(err, track.cov_m2[ok]))
    assert mine["n_scored"] == ref["n_scored"]
    for key in ("rmse_3d_m", "rmse_x_m", "rmse_y_m", "rmse_z_m", "median_m", "iqr_m", "p95_m", "max_m", "coverage_95"):
        assert mine[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), key


def test_interpolation_matches_evaluate():
    _, tt, tp = _fixture()
    t = np.array([tt[0], tt[5] + 4_000_000, tt[699] + 1, tt[699] + 300_000_000, tt[-1], tt[-1] + 1, tt[0] - 1])
    p1, k1 = bm.truth_at(t, tt, tp)
    p2, k2 = interpolate_truth(t, tt, tp)
    assert k1.tolist() == k2.tolist() == [True, True, False, False, True, False, False]
    np.testing.assert_allclose(p1[k1], p2[k2], rtol=0, atol=1e-12)


def test_quantile_and_rmse_by_hand():
    x = np.array([4.0, 1.0, 3.0, 2.0])
    assert bm.quantile(x, 0.5) == 2.5
    assert bm.quantile(x, 0.25) == 1.75
    assert bm.rmse(np.array([3.0, 4.0])) == pytest.approx(math.sqrt(12.5))
    e = np.array([[0.3, 0.4, 0.0], [0.0, 0.0, 0.0]])
    s = bm.summary(e, np.array([1.0, 8.0]))
    assert s["rmse_3d_m"] == pytest.approx(math.sqrt(0.125)) and s["coverage_95"] == 0.5


def test_improvement_definition():
    # docs/errata.md item 8 / Table III Seq 1: Geo-LSTM 0.105 vs WLS 0.176 -> +40.3 %
    assert bm.improvement(0.105, 0.176) == pytest.approx(0.4034, abs=1e-4)
    assert bm.improvement(0.2, 0.1) == pytest.approx(-1.0)
    assert math.isnan(bm.improvement(0.1, 0.0))


def test_ranksum_known_case():
    # x all below y: rank sum 6, mean 10.5, sd sqrt(3*3*7/12); z = -1.9640, p = 0.04953 (two-sided)
    z = (6 - 10.5) / math.sqrt(3 * 3 * 7 / 12)
    p_hand = math.erfc(abs(z) / math.sqrt(2))
    assert bm.ranksum_p([1, 2, 3], [4, 5, 6]) == pytest.approx(p_hand, rel=1e-9)
    assert p_hand == pytest.approx(0.04953, abs=1e-5)
    assert bm.ranksum_p([1, 2, 3], [1, 2, 3]) == pytest.approx(1.0)
    rng = np.random.default_rng(5)
    assert bm.ranksum_p(rng.normal(0, 1, 500), rng.normal(0.5, 1, 500)) < 0.005
    assert math.isnan(bm.ranksum_p([], [1.0]))


def test_singular_covariance_is_not_covered():
    e = np.array([[0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])
    cov = np.array([np.zeros((3, 3)), np.eye(3)])
    m2 = bm.mahalanobis2(e, cov)
    assert math.isinf(m2[0]) and m2[1] == pytest.approx(0.01)
