from robot_bridge.bench import STAGES, bench_stages


def test_bench_returns_every_stage_with_n_integer_durations():
    # shape only: timing never decides a test (docs/architecture.md, Tests and benchmarks)
    res = bench_stages(n=3)
    assert set(res) == set(STAGES) == {"separation_capsules", "separation_meshes", "speed_scale",
                                       "trajectory_step", "tick_monitor"}
    assert all(len(v) == 3 and all(isinstance(x, int) and x > 0 for x in v) for v in res.values())
