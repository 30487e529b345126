"""The JSON/table writers on a tiny real run (one seed, 4 s of each drill task, sgl and wls)."""
import json

import pytest

from hrc_localizer.benchmark import benchmark
from hrc_localizer.benchmark.suites import SUITES, group_units


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    res = benchmark("drill-tasks", seeds=[101], out_dir=out, methods=["wls", "sgl", "geo-lstm"], plots=False,
                    progress=False, duration_s=4.0, command="test")
    return out, res


def test_results_json(tiny):
    out, res = tiny
    d = json.loads((out / "results.json").read_text())
    assert d["suite"] == "drill-tasks" and d["seeds"] == [101] and d["scenarios"] == ["task1", "task2", "task3"]
    assert d["versions"]["hrc_localizer"]
    assert len(d["units"]) == 3 and len(d["runs"]) == 1
    m = d["runs"][0]["metrics"]
    assert set(m) >= {"wls", "sgl"}
    assert 0.0 < m["wls"]["rmse_3d_m"] < 1.0 and 0.0 <= m["wls"]["coverage_95"] <= 1.0
    # the run pools the three units' ticks
    assert m["wls"]["n_scored"] == sum(u["metrics"]["wls"]["n_scored"] for u in d["units"])
    assert d["average"]["wls"]["rmse_3d_m"] == pytest.approx(m["wls"]["rmse_3d_m"])
    assert [t["target"] for t in d["targets"]][0].startswith("geo-lstm")
    if d["methods"]["geo-lstm"]["status"] == "skipped":
        assert d["methods"]["geo-lstm"]["reason"]
        assert all(t["pass"] is None for t in d["targets"])
    else:
        assert "ranksum_p_vs_geo-lstm" in m["wls"] and "improvement_of_geo-lstm" in m["sgl"]


def test_table_md(tiny):
    out, _ = tiny
    t = (out / "table.md").read_text()
    assert "## Seq 1 (seed 101)" in t and "## Average over 1 runs" in t and "## Targets" in t
    assert "| WLS | " in t and "| SGL | " in t
    assert "0.176" in t  # the paper column (Table III Seq 1, WLS)
    assert t.count("\n- ") >= 5  # one line per target (plus notes)


def test_grouping():
    g = group_units(SUITES["drill-tasks"], [101, 102])
    assert g[1][0].startswith("Seq 2") and g[1][1] == [("task1", 102), ("task2", 102), ("task3", 102)]
    g = group_units(SUITES["arm-trajectories"], [101, 102])
    assert len(g) == 3 and g[0][1] == [("arm1", 101), ("arm1", 102)]


def test_plots(tiny, tmp_path):
    pytest.importorskip("matplotlib")
    from hrc_localizer.benchmark.plots import plot_errors, plot_trajectories
    _, res = tiny
    assert plot_errors(res["run"], res["scores"], tmp_path / "e.png").stat().st_size > 1000
    assert plot_trajectories(res["run"], tmp_path / "t.png").stat().st_size > 1000
