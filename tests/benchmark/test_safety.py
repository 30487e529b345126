"""The near-field suite's tables: pooled Z_d coverage, summed stops and violations, targets; its seeds."""
import pytest

from hrc_localizer.benchmark.safety import class_stats, table_lines, targets
from hrc_localizer.benchmark.safety_runs import SafetyRun, plan_runs


def _row(group, method, outside, ticks, stops, violations=0, worst=(0.3, 0.4)):
    return {"scenario": group, "requested": method, "zd_outside_fraction": outside, "zd_ticks": ticks,
            "stops": stops, "nuisance_stops": 1, "violations": violations, "contacts": 0,
            "scaled_fraction": 0.1, "stopped_fraction": 0.2, "task_time_ratio": 1.2, "estimate_rmse_m": 0.1,
            "min_separation_m": 0.3, "min_margin_m": 0.1, "zd_worst": {"t_s": 1.0, "error_m": worst[0], "z_d_m": worst[1]}}


def test_coverage_pools_ticks_and_counts_sum():
    rows = [_row("lunge", "recommended", 0.0, 10000, 2), _row("lunge", "recommended", 0.003, 30000, 3, worst=(0.5, 0.3)),
            _row("lunge", "wls", 0.0, 20000, 4, violations=2)]
    stats = class_stats(rows)
    rec = stats["lunge"]["recommended"]
    assert rec["zd_outside_fraction"] == pytest.approx(0.003 * 30000 / 40000)
    assert rec["stops_total"] == 5 and rec["nuisance_stops_total"] == 2 and rec["zd_ticks"] == 40000
    assert rec["zd_worst"]["error_m"] == 0.5  # the largest excess over Z_d
    checks = {t["target"]: t["pass"] for t in targets(stats)}
    assert checks["lunge: recommended Z_d outside <= 0.1% of ticks"] is False  # 0.225 %
    assert checks["lunge: wls 0 violations"] is False and checks["lunge: recommended 0 violations"] is True
    text = "\n".join(table_lines(stats, {"recommended": "factor 1"}))
    assert "| lunge | recommended | 2 | 0.225% | 0.50 / 0.30 | 0 |" in text


def test_plan_covers_every_class_plain_and_with_the_campaigns_draw():
    runs = plan_runs(("task1", "lunge"), (101, 102), ("recommended", "wls"))
    assert len(runs) == 16 and {r.group for r in runs} == {"task1", "task1+faults", "lunge", "lunge+faults"}
    drawn = SafetyRun("lunge", 101, "faults", "wls").overrides()
    assert "uwb__nlos_bursts" in drawn and drawn["duration_s"] == 20.0
    assert SafetyRun("lunge", 101, "plain", "wls").overrides() == {}


def test_calibration_seeds_are_refused_as_report_seeds(capsys):
    from hrc_localizer.cli import main
    from hrc_localizer.uncertainty import load_calibration
    fitted = sorted({s for p in load_calibration().provenance.values() for s in p["seeds"]})
    assert main(["benchmark", "--suite", "near-field", "--seeds", str(fitted[0]), "--out", "unused"]) == 2
    assert "uncertainty calibration's" in capsys.readouterr().err
