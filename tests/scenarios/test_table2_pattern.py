"""The paper's Table II LOS/NLOS pattern must emerge from the geometry of the tasks (it is not scripted).

Table II: Task 1 A LOS, B/C/D LOS/NLOS; Task 2 A and D LOS/NLOS, B and C LOS; Task 3 A LOS/NLOS, B, C, D LOS.
"LOS" is read as at most 10 % blocked, "LOS/NLOS" as 5-99 % blocked (averaged over three seeds).
"""
import numpy as np
import pytest

PATTERN = {
    "task1": {"A": "LOS", "B": "MIX", "C": "MIX", "D": "MIX"},
    "task2": {"A": "MIX", "B": "LOS", "C": "LOS", "D": "MIX"},
    "task3": {"A": "MIX", "B": "LOS", "C": "LOS", "D": "LOS"},
}


@pytest.mark.parametrize("task", sorted(PATTERN))
def test_table_ii_pattern_emerges(run, task):
    fractions = [run(task, seed).ranges.nlos_fraction() for seed in (1, 2, 3)]
    for anchor, expected in PATTERN[task].items():
        f = float(np.mean([x[anchor] for x in fractions]))
        if expected == "LOS":
            assert f <= 0.10, f"{task} anchor {anchor}: {f:.0%} NLOS, Table II says LOS"
        else:
            assert 0.05 <= f <= 0.99, f"{task} anchor {anchor}: {f:.0%} NLOS, Table II says LOS/NLOS"


def test_nlos_comes_from_the_body_and_the_table(run):
    k = run("task1", 1).ranges.kind_fractions()
    assert k["B"]["furniture"] > 0.0    # the table top over the drill
    assert k["D"]["body"] > 0.0         # the squatting worker's own body
