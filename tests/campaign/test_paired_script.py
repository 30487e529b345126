"""scripts/campaign_paired.py: two campaigns of one plan compared on the worlds both finished."""
import gzip
import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "campaign_paired.py"
spec = importlib.util.spec_from_file_location("campaign_paired", SCRIPT)
paired = importlib.util.module_from_spec(spec)
spec.loader.exec_module(paired)


def _row(scenario, index, margin, stopped, violations=0, cycles=0, outside=0.0):
    return {"scenario": scenario, "requested": "recommended", "index": index, "min_margin_m": margin,
            "stopped_fraction": stopped, "mean_scale": 0.5 * (1.0 - stopped), "violations": violations,
            "contacts": 0, "cycles_completed": cycles, "task_time_ratio": 2.0 if cycles else None,
            "zd_outside_fraction": outside, "zd_ticks": 1000}


def test_only_worlds_both_finished_are_paired_and_each_side_is_counted(tmp_path):
    base = [_row("lunge", 0, 0.5, 0.6), _row("lunge", 1, 0.4, 0.8), _row("lunge", 2, 0.3, 0.9)]
    other = [_row("lunge", 0, 0.45, 0.4, cycles=1, outside=0.002), _row("lunge", 1, 0.1, 0.2, violations=1)]
    a, b = tmp_path / "a.jsonl.gz", tmp_path / "b.jsonl"
    with gzip.open(a, "wt") as f:
        f.write("".join(json.dumps(r) + "\n" for r in base))
    b.write_text("".join(json.dumps(r) + "\n" for r in other) + '{"scenario": "lu')  # a line being written
    lines = paired.paired_table(paired.read_rows(a), paired.read_rows(b), ("A", "B"))
    assert lines[0].startswith("2 worlds finished in both (A: 3, B: 2)")
    row_a = next(x for x in lines if x.startswith("| lunge | A |"))
    row_b = next(x for x in lines if x.startswith("| lunge | B |"))
    assert row_a == "| lunge | A | 2 | 0 | 0 | 0.400 | 0.0000% | 70.0% | 0.150 | 0 | 0 |"
    assert row_b == "| lunge | B | 2 | 1 | 0 | 0.100 | 0.1000% | 30.0% | 0.350 | 1 | 2 |"
