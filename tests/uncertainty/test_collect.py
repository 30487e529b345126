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
    write_calibration(path, {("method", "m1"): method_table("m1", fit.numbers(), prov, {"ok": fit.ok.outside_fraction})})
    write_calibration(path, {("method", "m2"): method_table("m2", {"factor": 1.0, "floor_m": 0.2, "degraded_factor": 1.5,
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


def test_each_sense_of_z_d_keeps_the_other_senses_tables(tmp_path):
    numbers = {"factor": 1.1, "floor_m": 0.02, "degraded_factor": 1.2, "degraded_floor_m": 0.1}
    path = tmp_path / "u.toml"
    write_calibration(path, {("method", "m1"): method_table("m1", numbers, {"z_d_along": "largest_axis"}, {})})
    along = {**numbers, "factor": 1.7}
    write_calibration(path, {("along_normal", "m1"): method_table("m1", along, {"z_d_along": "normal"},
                                                                  {"ok": {"lunge": 0.0001}}, "along_normal")})
    write_calibration(path, {("method", "m1"): method_table("m1", {**numbers, "factor": 1.3}, {}, {})})
    back = load_calibration(path)
    assert back.for_method("m1").factor == 1.3 and back.for_method("m1", "normal").factor == 1.7
    assert back.along_normal_provenance["m1"]["fit_outside_fraction"]["ok"]["lunge"] == 0.0001
    assert path.read_text().index("[method.") < path.read_text().index("[along_normal.")


def test_runs_on_a_dask_cluster_gather_exactly_what_they_gather_one_by_one():
    """`calibrate-uncertainty --workers 2`: the same terms, in the same order, so the same fit."""
    from hrc_localizer.benchmark.safety_runs import plan_runs
    from hrc_localizer.uncertainty.collect import gather
    runs = plan_runs(("lunge",), (1001,), ("wls",), duration_s=1.5, z_d_along="normal")
    here, names_here = gather(runs)
    dask, names_dask = gather(runs, workers=2)
    assert names_here == names_dask == {"wls": "wls"}
    assert here.keys() == dask.keys() and here["wls"].keys() == dask["wls"].keys()
    assert here["wls"]["ok"].keys() == {"lunge", "lunge+faults"}
    for status, groups in here["wls"].items():
        assert groups.keys() == dask["wls"][status].keys()
        for group, terms in groups.items():
            for field in terms._fields:
                np.testing.assert_array_equal(getattr(terms, field), getattr(dask["wls"][status][group], field))
    assert sum(len(t.err_m) for t in here["wls"]["ok"].values()) > 1000  # monitor ticks of 1.5 s runs
