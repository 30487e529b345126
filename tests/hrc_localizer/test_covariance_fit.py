"""The covariance factor `calibrate` fits on its log (`hrc_localizer.covariance_fit`): none where the
covariance is honest, one that makes it honest on *another* log of the same cell where slow range errors
make the filter overconfident or where the models are pessimistic, the `[covariance]` table it is written
to, and the supervisor applying it."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hrc_localizer.calibrate import calibrate, calibrated_cell
from hrc_localizer.cell import CovarianceFit, parse_cell
from hrc_localizer.cli import main
from hrc_localizer.covariance_fit import CHI2_3DOF_95, fit_covariance, mahalanobis2
from hrc_localizer.errors import InputError
from hrc_localizer.estimate import Status
from hrc_localizer.evaluate import interpolate_truth
from hrc_localizer.methods import make_estimator, recommended_estimator
from hrc_localizer.pipeline import localize
from hrc_localizer.sensor_log import SensorLog, write_sensor_log
from tests.hrc_localizer import synth as S

ANCHORS = S.MIXED_ANCHORS
BASE = S.make_cell(ANCHORS)
TRAJ = S.circle((0.0, 0.0, 1.2), 1.5, 12.0, z_amp_m=0.3)
OFFSETS = {"A": 0.2, "B": 0.3, "C": 0.25, "D": 0.15}


def recording(seed: int, slow_sd_m: float, duration_s: float = 60.0) -> SensorLog:
    """A 60 s log of the cell with white range noise (0.05 m) and slow range errors (Gauss-Markov, 8 s)."""
    cfg = S.SynthConfig(duration_s=duration_s, seed=seed, range_sd_m=0.05, range_corr_sd_m=slow_sd_m,
                        range_corr_tau_s=8.0, baro_sd_pa=1.0, imu_rate_hz=None, offsets_m=OFFSETS)
    return SensorLog(f"synth-{seed}.csv", tuple(S.generate(ANCHORS, TRAJ, cfg)), tuple(ANCHORS), (), True, True, False)


def inside_fraction(log: SensorLog, cell) -> float:
    """Fraction of the recommended estimator's ticks with the truth inside its 95 % ellipsoid."""
    out = localize(log.records, cell, make_estimator(None, cell))
    t = np.array([e.t_ns for e in out])
    truth, known = interpolate_truth(t, *log.truth())
    p, cov = np.array([e.p_m for e in out])[known], np.array([e.cov_m2 for e in out])[known]
    return float(np.mean(mahalanobis2(p - truth[known], cov) <= CHI2_3DOF_95))


def test_an_honest_covariance_gets_no_factor():
    # slow errors of 0.05 m: the models' covariance puts 97 % inside, within the honest band
    fit, line = fit_covariance(recording(1, 0.05), BASE, "honest")
    assert fit is None and "honest" in line


def fitted_and_checked(slow_sd_m: float) -> tuple[CovarianceFit | None, str, float, float]:
    """(the fit on one log, its line, the fraction inside on another log of the cell without it, with it)."""
    calibration, other = recording(1, slow_sd_m), recording(2, slow_sd_m)
    cell = calibrated_cell(BASE, calibrate(calibration, BASE))
    fit, line = fit_covariance(calibration, BASE, "calibration.csv")
    assert fit is not None, line
    return fit, line, inside_fraction(other, cell), inside_fraction(other, replace(cell, covariance=fit))


def test_a_factor_fitted_on_one_log_makes_another_log_of_the_cell_honest():
    fit, line, before, after = fitted_and_checked(0.2)
    assert 1.1 < fit.factor < 3.0, line
    assert "calibration.csv" in fit.fitted_on
    # the calibrated offsets soak up the calibration log's slow errors: another log is overconfident
    assert before < 0.85
    assert 0.90 <= after <= 0.98


def test_a_pessimistic_covariance_is_narrowed_within_its_limit():
    # no slow errors where the models allow for them: nearly every tick inside the 95 % ellipsoid
    fit, line, before, after = fitted_and_checked(0.0)
    assert 0.5 <= fit.factor < 0.9, line
    assert before > 0.98
    assert 0.90 <= after <= 0.98


def test_a_singular_covariance_counts_as_outside():
    err = np.array([[0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])
    cov = np.stack([np.eye(3) * 0.01, np.diag([0.01, 0.01, 0.0])])
    assert mahalanobis2(err, cov).tolist() == [pytest.approx(1.0), np.inf]


def test_a_log_too_short_for_two_halves_is_not_checked():
    fit, line = fit_covariance(recording(1, 0.2, duration_s=40.0), BASE)
    assert fit is None and "not checked" in line and "need 50 s" in line


def test_the_supervisor_widens_the_covariance_by_the_factor_squared_and_moves_nothing():
    log, wide = recording(3, 0.05, duration_s=10.0), replace(BASE, covariance=CovarianceFit(1.5))
    plain = localize(log.records, BASE, make_estimator(None, BASE))
    scaled = localize(log.records, wide, make_estimator(None, wide))
    assert {e.status for e in plain} >= {Status.LOST, Status.OK}
    for a, b in zip(plain, scaled, strict=True):
        assert np.array_equal(a.p_m, b.p_m, equal_nan=True) and a.status == b.status
        assert np.array_equal(b.cov_m2, a.cov_m2 if a.status is Status.LOST else a.cov_m2 * 2.25)
    assert "covariance x1.5 as calibrated" in recommended_estimator(wide)[1]


def test_the_covariance_table_round_trips_and_is_checked():
    cell = parse_cell(S.PAPER_CELL_TOML + '[covariance]\nfactor = 1.2345\nfitted_on = "cal.csv: 80 % inside"\n')
    assert cell.covariance == CovarianceFit(1.2345, "cal.csv: 80 % inside")
    assert parse_cell(cell.to_toml()).covariance == cell.covariance
    for table, why in (("factor = 0.4", r"covariance.factor'.*>= 0.5"),
                       ("fitted_on = \"x\"", r"covariance.factor'.*missing"),
                       ("factor = 1.2\nscale = 2", r"covariance.scale'.*unknown")):
        with pytest.raises(InputError, match=why):
            parse_cell(S.PAPER_CELL_TOML + "[covariance]\n" + table + "\n")


def test_calibrate_writes_the_factor_into_the_cell(tmp_path, capsys):
    write_sensor_log(tmp_path / "log.csv", recording(1, 0.2).records, anchor_ids=list(ANCHORS))
    (tmp_path / "cell.toml").write_text(BASE.to_toml())
    assert main(["calibrate", str(tmp_path / "log.csv"), "--cell", str(tmp_path / "cell.toml"),
                 "--out", str(tmp_path / "cal.toml")]) == 0
    assert "covariance: factor" in capsys.readouterr().out
    cell = parse_cell((tmp_path / "cal.toml").read_text())
    assert cell.covariance is not None and cell.covariance.factor > 1.1
    assert str(tmp_path / "log.csv") in cell.covariance.fitted_on
