"""The simulated robot port keeps the arm on the loop's clock when deadlines are missed, without the
finite-difference limit violations a naive jump would cause (robot_bridge's SimulatedPanda checks them)."""
from __future__ import annotations

import hrc_localizer.runtime.timing as timing
from hrc_localizer.runtime.session import RunOptions, run


def test_missed_deadlines_neither_fault_the_robot_nor_burst(monkeypatch, tmp_path):
    stalls = {2_000_000_000: 2_500_000, 2_500_000_000: 1_200_000, 3_100_000_000: 5_500_000}
    orig = timing.SimulatedPacer.wait_until

    def stalling(self, deadline_ns):
        orig(self, deadline_ns)
        if deadline_ns in stalls:
            self.clock.advance_ns(stalls[deadline_ns])

    monkeypatch.setattr(timing.SimulatedPacer, "wait_until", stalling)
    monkeypatch.setattr(timing.SimulatedPacer, "lands_on_deadlines", False)
    summary, _ = run(RunOptions(scenario="task1", duration_s=4, out=str(tmp_path / "r.mcap"), plot=False,
                                method="wls"), note=lambda *_: None)
    assert summary["deadline_misses_by_loop"]["monitor"] == 2 + 1 + 5
    assert summary["robot_faults"] == 0
    assert summary["moving_fraction"] > 0.3  # the arm really moved through the stalls
