"""The shipped calibration keeps the true hand inside Z_d on held-out runs where the estimator's own
covariance does not (wls) or leaves ticks outside (the recommended estimator): remove or loosen the
calibration and this fails.

The bound: a 20 s run has ~400 estimates (20 Hz), each judged for 50 monitor ticks (1 kHz). If each
estimate is outside Z_d with probability p <= 0.001 (what the monitor's 99.9 % promises), the number of
outside estimates is Binomial(400, p) and P(>= 3) <= 0.8 %: an honest calibration leaves at most two
estimates, 100 of the ~19,945 counted ticks (0.5 %), outside on a run it never saw. The runs are seeded,
so the test is deterministic; the bound says why a correct calibration cannot be expected to do better on
one run, and the uncalibrated run shows the case is one where it matters."""
import pytest

from hrc_localizer.benchmark.safety_runs import SafetyRun, execute

MAX_OUTSIDE_TICKS = 100  # two 20 Hz estimates of 50 monitor ticks (see module doc)
HELD_OUT_SEED = 101  # the benchmark's held-out seeds (101..); the calibration used 1001..1003

# the worst held-out runs of the near-field suite uncalibrated (docs/benchmark.md): the lunge with the
# recommended estimator (92 ticks outside uncalibrated since the Geo-LSTM knows the near field; 195 with the
# model before), task1 with wls (805)
CASES = [SafetyRun("lunge", HELD_OUT_SEED, "plain", "recommended"), SafetyRun("task1", HELD_OUT_SEED, "plain", "wls")]


@pytest.mark.parametrize("run", CASES, ids=lambda r: f"{r.group}-{r.method}")
def test_held_out_run_stays_inside_z_d_only_with_the_calibration(run):
    raw = execute(run, uncertainty="none")
    calibrated = execute(run)
    outside = lambda s: round(s["zd_outside_fraction"] * s["zd_ticks"])  # noqa: E731
    assert raw["zd_ticks"] > 19_000 and calibrated["zd_ticks"] == raw["zd_ticks"]
    # uncalibrated, wls is far beyond the bound; the recommended estimator's own covariance is now within it
    # on this run, but still leaves ticks outside that the calibration covers
    assert outside(raw) > (MAX_OUTSIDE_TICKS if run.method == "wls" else 50), f"uncalibrated: {outside(raw)} ticks outside Z_d"
    assert outside(calibrated) < outside(raw) / 10
    assert outside(calibrated) <= MAX_OUTSIDE_TICKS, f"calibrated: {outside(calibrated)} ticks outside Z_d"
    assert calibrated["violations"] == 0


def test_along_the_normal_the_calibration_fitted_on_whole_tasks_holds_a_held_out_minute():
    """Z_d along the normal (`run --z-d-along normal`) with its own calibration (`[along_normal]`, fitted on
    whole 60 s drill tasks): task1's minute on seed 1, where a horizontal slide of the estimate (0.45 m at
    sd 0.12 m, ~21 s) left 0.43 % of the ticks outside with the first fit along the normal (20 s runs, seeds
    1001-1003). The bound is the module doc's for 1200 estimates: P(>= 5 outside) <= 0.8 %."""
    run = SafetyRun("task1", 1, "plain", "recommended", 60.0, "normal")
    raw, calibrated = execute(run, uncertainty="none"), execute(run)
    outside = lambda s: round(s["zd_outside_fraction"] * s["zd_ticks"])  # noqa: E731
    assert calibrated["zd_ticks"] > 55_000
    assert outside(raw) > 4 * 50, f"uncalibrated: {outside(raw)} ticks outside Z_d"
    assert outside(calibrated) <= 4 * 50, f"calibrated: {outside(calibrated)} ticks outside Z_d"
    assert calibrated["violations"] == 0 and calibrated["contacts"] == 0
