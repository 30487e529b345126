"""Z_d holds the true hand on held-out runs: for wls only with the shipped calibration (its own covariance
leaves hundreds of ticks outside: remove or loosen the calibration and this fails); for the recommended
estimator with none, since its protection covariance and acceleration input leave its fit nothing to add
(the shipped table for it is the identity, 1.0x + 0 mm, fitted on seeds 1001-1030).

The bound: a 20 s run has ~400 estimates (20 Hz), each judged for 50 monitor ticks (1 kHz). If each
estimate is outside Z_d with probability p <= 0.001 (what the monitor's 99.9 % promises), the number of
outside estimates is Binomial(400, p) and P(>= 3) <= 0.8 %: an honest calibration leaves at most two
estimates, 100 of the ~19,945 counted ticks (0.5 %), outside on a run it never saw. The runs are seeded,
so the test is deterministic; the bound says why a correct calibration cannot be expected to do better on
one run."""
import pytest

from hrc_localizer.benchmark.safety_runs import SafetyRun, execute

MAX_OUTSIDE_TICKS = 100  # two 20 Hz estimates of 50 monitor ticks (see module doc)
HELD_OUT_SEED = 101  # the benchmark's held-out seeds (101..); the calibration used 1001..1030


JUDGED = ("zd_outside_fraction", "violations", "contacts", "min_margin_m", "stopped_fraction", "scaled_fraction")


def _outside(summary: dict) -> int:
    return round(summary["zd_outside_fraction"] * summary["zd_ticks"])


def test_a_held_out_run_stays_inside_z_d_only_with_wls_calibration():
    """task1, the near-field suite's worst held-out run for wls uncalibrated (805 ticks outside)."""
    run = SafetyRun("task1", HELD_OUT_SEED, "plain", "wls")
    raw, calibrated = execute(run, uncertainty="none"), execute(run)
    assert raw["zd_ticks"] > 19_000 and calibrated["zd_ticks"] == raw["zd_ticks"]
    assert _outside(raw) > MAX_OUTSIDE_TICKS, f"uncalibrated: {_outside(raw)} ticks outside Z_d"
    assert _outside(calibrated) < _outside(raw) / 10
    assert _outside(calibrated) <= MAX_OUTSIDE_TICKS, f"calibrated: {_outside(calibrated)} ticks outside Z_d"
    assert calibrated["violations"] == 0


@pytest.mark.parametrize("scenario", ["lunge", "task1"])
def test_the_recommended_estimator_keeps_held_out_runs_inside_z_d_uncalibrated(scenario):
    """The lunge (92 ticks outside uncalibrated before the acceleration input and the protection
    covariance) and wls's worst run: within the bound with no calibration, and the shipped one changes
    nothing (it is the identity for this estimator)."""
    run = SafetyRun(scenario, HELD_OUT_SEED, "plain", "recommended")
    raw, calibrated = execute(run, uncertainty="none"), execute(run)
    assert raw["zd_ticks"] > 19_000
    assert _outside(raw) <= MAX_OUTSIDE_TICKS, f"uncalibrated: {_outside(raw)} ticks outside Z_d"
    assert {k: calibrated[k] for k in JUDGED} == {k: raw[k] for k in JUDGED}
    assert raw["violations"] == 0


def test_along_the_normal_a_held_out_minute_stays_inside_z_d():
    """Z_d along the normal (`run --z-d-along normal`, its own calibration `[along_normal]` fitted on whole
    60 s drill tasks): task1's minute on seed 1, where a horizontal slide of the estimate (0.45 m at sd
    0.12 m, ~21 s) left 0.43 % of the ticks outside with the first fit along the normal, before the
    acceleration input and the protection covariance. The bound is the module doc's for 1200 estimates:
    P(>= 5 outside) <= 0.8 %."""
    run = SafetyRun("task1", 1, "plain", "recommended", 60.0, "normal")
    raw, calibrated = execute(run, uncertainty="none"), execute(run)
    assert calibrated["zd_ticks"] > 55_000
    for name, summary in (("uncalibrated", raw), ("calibrated", calibrated)):
        assert _outside(summary) <= 4 * 50, f"{name}: {_outside(summary)} ticks outside Z_d"
        assert summary["violations"] == 0 and summary["contacts"] == 0
