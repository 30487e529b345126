"""The fused estimate's protection covariance (`FusionParams.protection_covariance`, estimators/fused.py),
judged against the simulator's truth on the held-out world that showed why it is needed."""
from __future__ import annotations

import numpy as np
import pytest

from firmware_io.records import TruthSample
from hrc_localizer.estimators.fused import EkfWithLearned, FusionParams, SnapshotSupervisor
from hrc_localizer.estimators.robust_ekf import RobustEkf, RobustEkfParams
from hrc_localizer.learned import make_learned
from hrc_localizer.methods import resolve
from hrc_localizer.pipeline import localize
from robot_bridge.ssm import SsmParams
from tests.hrc_localizer.test_integrity_e2e import simulated  # the default cell calibrated as the simulation did

pytest.importorskip("onnxruntime")


def _outside_ticks(protect: bool) -> tuple[int, int]:
    """(ticks with the true hand farther from the estimate than k(99.9 %) sqrt(lambda_max) of the covariance
    Z_d is sized from, ticks scored) for the recommended estimator with the IMU's acceleration as input,
    task1 seed 104 (held out: never trained, tuned or calibrated on), its first 20 s. No floor and no age
    term: stricter than the monitor's Z_d."""
    cell, records = simulated("task1", 104, 20.0)
    ekf = SnapshotSupervisor(RobustEkf(cell, RobustEkfParams(accel_input=True)))
    fused = EkfWithLearned(ekf, make_learned("geo-lstm", cell, resolve("recommended", cell).model_path),
                           params=FusionParams(protection_covariance=protect))
    sensor = [r for r in records if not isinstance(r, TruthSample)]
    truth = [r for r in records if isinstance(r, TruthSample)]
    tt, tp = np.array([r.t_ns for r in truth]), np.array([r.p_m for r in truth])
    k = SsmParams().z_d_k
    outside = scored = 0
    for e in localize(sensor, cell, fused):
        i = np.searchsorted(tt, e.t_ns)
        if e.t_ns < tt[0] + 1e9 or i >= len(tt) or not np.isfinite(e.p_m).all():
            continue
        scored += 1
        outside += np.linalg.norm(e.p_m - tp[i]) > k * np.sqrt(np.linalg.eigvalsh(e.bound_cov_m2)[-1])
    return outside, scored


def test_the_protection_covariance_covers_a_filter_that_refused_the_right_network():
    """In task1 seed 104 the filter alone is 0.4-0.5 m off with a 0.11 m sd (1.4 s, 15.3 s) while the
    Geo-LSTM it refused is within 0.05-0.14 m: without the protection covariance the true hand is outside
    on some ticks, with it on none."""
    without, scored = _outside_ticks(False)
    with_it, _ = _outside_ticks(True)
    assert scored > 300
    assert without >= 5
    assert with_it == 0
