"""The calibration file and the calibrated covariance."""
import numpy as np
import pytest

from hrc_localizer.errors import InputError
from hrc_localizer.uncertainty import IDENTITY, SHIPPED_PATH, UncertaintyCalibration, load_calibration, parse_calibration

GOOD = """format_version = 1
[method."wls"]
factor = 1.5
floor_m = 0.1
degraded_factor = 2.0
degraded_floor_m = 0.3
"""
NUMS = "factor = 1.0\nfloor_m = 0.0\ndegraded_factor = 1.0\ndegraded_floor_m = 0.0\n"


def test_covariance_is_factor_squared_plus_floor_squared_per_status():
    cal = UncertaintyCalibration("wls", factor=1.5, floor_m=0.1, degraded_factor=2.0, degraded_floor_m=0.3)
    cov = np.diag([0.01, 0.02, 0.04])
    np.testing.assert_allclose(cal.covariance(cov, "ok"), 2.25 * cov + 0.01 * np.eye(3))
    np.testing.assert_allclose(cal.covariance(cov, "degraded"), 4.0 * cov + 0.09 * np.eye(3))
    assert cal.covariance(cov, "lost") is cov  # the monitor stops for a lost hand whatever its Z_d
    assert IDENTITY.covariance(cov, "ok") is cov


def test_parse_names_the_method_and_source():
    f = parse_calibration(GOOD, "cal.toml")
    cal = f.for_method("wls")
    assert (cal.factor, cal.floor_m, cal.degraded_factor, cal.degraded_floor_m) == (1.5, 0.1, 2.0, 0.3)
    assert cal.source.startswith("cal.toml sha256 ")
    assert f.for_method("lskf").is_identity


@pytest.mark.parametrize("text, needle", [
    ("format_version = 2\n[method.wls]\n" + NUMS, "format_version"),
    ("format_version = 1\n", "no [method.NAME] tables"),
    ("format_version = 1\n[method.wls]\nfactor = 1.0\n", "method.wls.floor_m"),
    ("format_version = 1\n[method.wls]\n" + NUMS.replace("factor = 1.0", "factor = 0.0", 1), "factor must be finite and >= 0.001"),
    ("format_version = 1\n[method.wls]\n" + NUMS.replace("degraded_floor_m = 0.0", "degraded_floor_m = -0.1"),
     "degraded_floor_m must be finite and >= 0"),
    ("format_version = 1\n[method.wls]\n" + NUMS.replace("floor_m = 0.0", 'floor_m = "a"', 1), "floor_m must be"),
    ("format_version = [\n", "not valid TOML"),
])
def test_bad_files_are_one_line_errors(text, needle):
    with pytest.raises(InputError, match=needle.replace("[", r"\[").replace(".", r"\.")) as exc:
        parse_calibration(text, "cal.toml")
    assert str(exc.value).startswith("cal.toml") and "\n" not in str(exc.value)


def test_the_shipped_file_calibrates_the_recommended_estimator_and_wls():
    shipped = load_calibration(SHIPPED_PATH)
    for name in ("robust-ekf+snapshot+geo-lstm", "wls"):
        cal = shipped.for_method(name)
        # calibrated from the shipped file (a fit that needs no widening, 1.0x + 0 mm, is a result too)
        assert cal.source.startswith("uncertainty.toml sha256 ") and cal.factor >= 1.0
        prov = shipped.provenance[name]
        # the numbers say where they came from, and not from the seeds the benchmark reports on (101..)
        assert prov["command"].startswith("hrc-localizer calibrate-uncertainty") and prov["date"]
        assert prov["seeds"] and min(prov["seeds"]) > 1000 and prov["ticks"] > 100_000
        assert prov["target_outside_fraction"] <= 0.001


def test_z_d_along_the_normal_has_its_own_tables_and_never_borrows_the_largest_axis_ones():
    text = GOOD + '[along_normal."wls"]\nfactor = 1.2\nfloor_m = 0.05\ndegraded_factor = 1.3\ndegraded_floor_m = 0.2\n' \
        + '[method."lskf"]\n' + NUMS
    f = parse_calibration(text, "cal.toml")
    assert f.for_method("wls").factor == 1.5 and f.for_method("wls", "largest_axis").factor == 1.5
    along = f.for_method("wls", "normal")
    assert (along.factor, along.floor_m, along.degraded_factor, along.degraded_floor_m) == (1.2, 0.05, 1.3, 0.2)
    assert along.source.endswith("along_normal") and along.source != f.for_method("wls").source
    # calibrated on the largest axis only: those numbers do not hold along a normal, so no silent fallback
    with pytest.raises(InputError, match=r"no calibration along the normal for 'lskf'.*--z-d-along normal"):
        f.for_method("lskf", "normal")
    assert f.for_method("sgl", "normal").is_identity  # calibrated in neither sense: uncalibrated, as before
    with pytest.raises(InputError, match=r"along_normal\.wls\.floor_m"):
        parse_calibration(GOOD + '[along_normal."wls"]\nfactor = 1.2\n', "cal.toml")


def test_the_shipped_file_calibrates_the_recommended_estimator_along_the_normal_on_whole_tasks():
    shipped = load_calibration(SHIPPED_PATH)
    name = "robust-ekf+snapshot+geo-lstm"
    cal, prov = shipped.for_method(name, "normal"), shipped.along_normal_provenance[name]
    assert cal.factor >= 1.0 and prov["z_d_along"] == "normal" and prov["duration_s"] == "own"
    assert min(prov["seeds"]) > 1000 and len(prov["seeds"]) >= 10
    assert prov["command"].startswith("hrc-localizer calibrate-uncertainty") and "--z-d-along normal" in prov["command"]
