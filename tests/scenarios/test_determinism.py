import numpy as np

import scenarios
from hrc_localizer.scenario_bridge import paper_cell_spec


def _key(records):
    out = []
    for r in records:
        d = dict(vars(r))
        for k in ("ranges_m", "rssi_dbm"):
            if k in d:
                d[k] = tuple(sorted(d[k].items()))
        out.append((type(r).__name__, tuple(sorted(d.items()))))
    return out


def test_same_seed_gives_identical_records():
    a = scenarios.simulate("task2", 7, paper_cell_spec(), duration_s=10.0)
    b = scenarios.simulate("task2", 7, paper_cell_spec(), duration_s=10.0)
    assert _key(a.records) == _key(b.records)
    assert np.array_equal(a.truth[1], b.truth[1])


def test_different_seed_gives_different_motion_and_noise():
    a = scenarios.simulate("task2", 7, paper_cell_spec(), duration_s=10.0)
    b = scenarios.simulate("task2", 8, paper_cell_spec(), duration_s=10.0)
    assert not np.allclose(a.truth[1], b.truth[1])
    assert _key(a.records) != _key(b.records)


def test_records_are_time_ordered_and_complete():
    r = scenarios.simulate("task1", 3, paper_cell_spec(), duration_s=10.0)
    t = [x.t_ns for x in r.records]
    assert t == sorted(t)
    kinds = {type(x).__name__ for x in r.records}
    assert kinds == {"RangeFrame", "ImuSample", "BaroSample", "TruthSample"}
    assert {x.location for x in r.records if type(x).__name__ == "BaroSample"} == {"tag", "base"}


def test_changing_an_imu_parameter_leaves_the_motion_alone():
    a = scenarios.simulate("task3", 2, paper_cell_spec(), duration_s=5.0)
    b = scenarios.simulate("task3", 2, paper_cell_spec(), duration_s=5.0, imu__acc_noise_g=0.05)
    assert np.array_equal(a.truth[1], b.truth[1])


def test_list_names_the_required_scenarios():
    assert {"task1", "task2", "task3", "arm1", "arm2", "arm3"} <= set(scenarios.list_scenarios())


def test_unknown_scenario_and_override_are_refused():
    import pytest
    with pytest.raises(ValueError, match="unknown scenario"):
        scenarios.simulate("task9", 0, paper_cell_spec())
    with pytest.raises(ValueError, match="unknown override"):
        scenarios.simulate("task1", 0, paper_cell_spec(), uwb__no_such_key=1.0)
    with pytest.raises(ValueError, match="seed"):
        scenarios.simulate("task1", -1, paper_cell_spec())


def test_a_scenario_builds_on_its_base_file():
    from scenarios import config
    base, handover = config.load_data("shared-cell"), config.load_scenario("handover")
    assert "base" not in handover and handover["kind"] == "nearfield"
    assert handover["robot"] == base["robot"] and handover["worker"] == base["worker"]
    assert handover["approach"]["withdraw_s"] != base["approach"]["withdraw_s"]   # the scenario's own value wins
    assert handover["approach"]["ramp_s"] == base["approach"]["ramp_s"]           # the rest of the table is kept
