"""Randomised campaign runs: reproducible per (scenario, run_seed), pure, covering the documented ranges."""
import functools
import json

import numpy as np
import pytest

import scenarios
from hrc_localizer.scenario_bridge import paper_cell_spec
from scenarios import campaign, config

NEARFIELD = ("handover", "reach-in", "lunge", "occluded-approach", "dropout-near")
N_DRAWS = 200


@functools.lru_cache(maxsize=None)
def _draws(name):
    return tuple(campaign.draw(name, s) for s in range(N_DRAWS))


@pytest.mark.parametrize("name", NEARFIELD + ("task2",))
def test_a_draw_is_reproducible_and_seeds_differ(name):
    a, b = campaign.draw(name, 11), campaign.draw(name, 11)
    assert a == b
    assert json.loads(json.dumps(a)) == a      # JSON-friendly: a results file can hold it
    assert campaign.draw(name, 12) != a


def test_a_draw_is_pure_order_does_not_matter():
    forward = [campaign.draw("lunge", s) for s in range(5)]
    campaign.draw("handover", 99)
    backward = [campaign.draw("lunge", s) for s in reversed(range(5))]
    assert forward == backward[::-1]


def test_bad_seeds_are_refused():
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="run_seed"):
            campaign.draw("handover", bad)


@pytest.mark.parametrize("name", NEARFIELD)
def test_drawn_parameters_cover_their_documented_ranges(name):
    dist = config.load_data("campaign")["parameters"]
    specs = {**dist["nearfield"], **dist[name]}
    draws = _draws(name)
    for key, spec in specs.items():
        v = np.array([d[key] for d in draws], float)
        lo, hi = spec.get("uniform", spec.get("within"))
        assert v.min() >= lo and v.max() <= hi, key
        if "uniform" in spec:  # spread over the whole range, evenly
            width = hi - lo
            assert v.min() < lo + 0.05 * width and v.max() > hi - 0.05 * width, key
            assert abs(np.mean(v) - (lo + hi) / 2) < 0.06 * width, key
        else:
            mean, sd = spec["normal"]
            assert abs(np.mean(v) - mean) < 0.2 * sd and 0.7 * sd < np.std(v) < 1.1 * sd, key


def test_faults_follow_their_rates_and_stay_inside_the_run():
    faults = config.load_data("campaign")["faults"]
    draws = _draws("handover")
    run_min = config.load_scenario("handover")["duration_s"] / 60.0
    bursts = [b for d in draws for b in d["uwb__nlos_bursts"]]
    silent = [w for d in draws for w in d["radio__silent"]]
    outages = [d["uwb__anchor_outages"] for d in draws]
    # Poisson means within 4 standard errors
    for items, rate in ((bursts, faults["nlos_bursts"]["rate_per_min"]), (silent, faults["tag_dropouts"]["rate_per_min"])):
        mean = rate * run_min
        assert abs(len(items) / N_DRAWS - mean) < 4 * np.sqrt(mean / N_DRAWS)
    p = faults["anchor_failure"]["probability"]
    assert abs(np.mean([len(o) for o in outages]) - p) < 4 * np.sqrt(p * (1 - p) / N_DRAWS)
    assert all(len(o) <= 1 for o in outages)
    duration = run_min * 60.0
    for w in bursts + silent + [o for os in outages for o in os]:
        assert 0.0 <= w["start_s"] < duration
    assert {b["material"] for b in bursts} == set(faults["nlos_bursts"]["materials"])
    # anchors are indices into the cell's anchors: every anchor of a 4-anchor cell is hit, about equally
    per_anchor = np.bincount([b["anchor"] % 4 for b in bursts], minlength=4)
    assert per_anchor.min() > 0.6 * len(bursts) / 4
    lo, hi = faults["tag_dropouts"]["duration_s"]
    assert all(lo <= w["duration_s"] <= hi for w in silent)
    drift = np.array([d["baro__tag_drift_pa_per_min"] for d in draws])
    assert np.all(np.abs(drift) <= 9.0) and 2.0 < np.std(drift) < 3.5


def test_fault_windows_follow_a_shorter_run_and_any_cells_anchors():
    draws = [campaign.draw("task2", s, duration_s=5.0) for s in range(200)]
    assert all(d["duration_s"] == 5.0 for d in draws)
    windows = [w for d in draws for w in d["uwb__nlos_bursts"] + d["radio__silent"] + d["uwb__anchor_outages"]]
    assert windows and all(w["start_s"] < 5.0 for w in windows)
    three = scenarios.CellSpec(anchors={"N1": (0, 0, 2), "N2": (4, 0, 2), "N3": (0, 4, 2.5)})
    d = next(d for d in draws if d["uwb__anchor_outages"])
    r = scenarios.simulate("task2", 1, three, **d)           # an index fits any cell
    out = d["uwb__anchor_outages"][0]
    k = out["anchor"] % 3
    t = r.ranges.t_ns / 1e9
    window = (t >= out["start_s"]) & (t < out["start_s"] + out["duration_s"])
    assert r.ranges.dropped[window, k].all()


@pytest.mark.parametrize("name", NEARFIELD)
def test_a_drawn_run_simulates_and_is_re_made_exactly(name):
    d = campaign.draw(name, 5)
    a = scenarios.simulate(name, 5, paper_cell_spec(), **d)
    b = scenarios.simulate(name, 5, paper_cell_spec(), **campaign.draw(name, 5))
    assert [repr(x) for x in a.records] == [repr(x) for x in b.records]
    assert a.metadata["scenario_params"]["approach"]["phase_s"] == d["approach__phase_s"]
    assert a.metadata["sensor_params"]["uwb"]["nlos_bursts"] == d["uwb__nlos_bursts"]


@pytest.mark.parametrize("name", NEARFIELD)
def test_the_extremes_of_the_ranges_still_fit_the_event_in_the_run(name):
    """The latest event (every timing parameter at its top) and the earliest (phase low, moves long) both
    simulate: no drawn run is refused for an event outside the run."""
    spec = config.load_data("campaign")["parameters"][name]
    timing = {k: v["uniform"] for k, v in spec.items() if k.split("__")[1] in ("phase_s", "dwell_s", "withdraw_s")}
    moves = {k: v["uniform"] for k, v in spec.items() if k.split("__")[1] == "move_s"}
    late = {k: hi for k, (lo, hi) in timing.items()} | {k: hi for k, (lo, hi) in moves.items()}
    early = {k: lo for k, (lo, hi) in timing.items() if k.endswith("phase_s")} | {k: hi for k, (lo, hi) in moves.items()}
    if name == "lunge":
        early["approach__speed_mps"] = spec["approach__speed_mps"]["uniform"][0]
    for overrides in (late, early):
        scenarios.simulate(name, 1, paper_cell_spec(), **overrides)


def test_a_bad_distribution_is_named():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="approach__x"):
        campaign.sample(rng, {"gamma": [1, 2]}, "approach__x")
    with pytest.raises(ValueError, match="low <= high"):
        campaign.sample(rng, {"uniform": [2, 1]}, "k")
    with pytest.raises(ValueError, match="within its bounds"):
        campaign.sample(rng, {"normal": [5, 1], "within": [0, 1]}, "k")
    assert campaign.sample(rng, {"choice": ["a"]}, "k") == "a"
