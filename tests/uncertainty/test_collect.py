"""The calibration file the fit writes: read back exactly, other methods' tables kept, per status."""
import numpy as np

from hrc_localizer.uncertainty.collect import fit_method, method_table, write_calibration
from hrc_localizer.uncertainty.fit import Terms
from hrc_localizer.uncertainty.model import load_calibration


def _terms(rng, n, scale, sigma=0.05):
    err = np.linalg.norm(rng.normal(0.0, scale, (n, 3)), axis=1)
    return Terms(err, np.full(n, sigma), np.zeros(n))


def test_per_status_fit_written_and_read_back(tmp_path):
    rng = np.random.default_rng(7)
    gathered = {"ok": {"lunge": _terms(rng, 20000, 0.05), "task1": _terms(rng, 20000, 0.02)},
                "degraded": {"lunge": _terms(rng, 2000, 0.15)}}
    fit = fit_method(gathered, 0.001)
    assert fit.degraded.floor_m > fit.ok.floor_m  # the degraded ticks' larger errors get their own floor
    path = tmp_path / "u.toml"
    prov = {"seeds": [1001], "command": "hrc-localizer calibrate-uncertainty", "date": "2026-01-01"}
    write_calibration(path, {"m1": method_table("m1", fit.numbers(), prov, {"ok": fit.ok.outside_fraction})})
    write_calibration(path, {"m2": method_table("m2", {"factor": 1.0, "floor_m": 0.2, "degraded_factor": 1.5,
                                                       "degraded_floor_m": 0.4}, prov, {})})
    back = load_calibration(path)
    m1 = back.for_method("m1")
    assert (m1.factor, m1.floor_m) == (fit.ok.factor, round(fit.ok.floor_m, 6))
    assert (m1.degraded_factor, m1.degraded_floor_m) == (fit.degraded.factor, round(fit.degraded.floor_m, 6))
    assert back.for_method("m2").degraded_floor_m == 0.4  # written second, m1 kept
    assert back.provenance["m1"]["seeds"] == [1001]
    assert back.provenance["m1"]["fit_outside_fraction"]["ok"]["lunge"] <= 0.001


def test_without_degraded_ticks_the_ok_pair_serves_both():
    rng = np.random.default_rng(8)
    fit = fit_method({"ok": {"a": _terms(rng, 5000, 0.05)}}, 0.001)
    n = fit.numbers()
    assert fit.degraded is None and (n["degraded_factor"], n["degraded_floor_m"]) == (n["factor"], n["floor_m"])
