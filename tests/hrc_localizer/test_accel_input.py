"""The IMU's acceleration as the robust EKF's control input (hrc_localizer/estimators/accel_input.py)."""
from __future__ import annotations

import math

import numpy as np

from firmware_io.records import ImuSample
from hrc_localizer.estimators.accel_input import AccelInput
from hrc_localizer.estimators.robust_ekf import RobustEkf, RobustEkfParams
from hrc_localizer.height import G_MPS2
from hrc_localizer.pipeline import localize
from tests.hrc_localizer import synth as S

LUNGE_START_S, LUNGE_S, LUNGE_M = 10.0, 0.8, 1.2  # a minimum-jerk move: peak 1.875 * 1.2 / 0.8 = 2.8 m/s


class Lunge:
    """Still at (-1.2, 0, 1) m, then a minimum-jerk move of LUNGE_M along +x, then still again."""

    def _s(self, t: float) -> tuple[float, float, float]:
        u = min(max((t - LUNGE_START_S) / LUNGE_S, 0.0), 1.0)
        if u <= 0.0 or u >= 1.0:
            return (0.0 if u <= 0.0 else 1.0), 0.0, 0.0
        return (10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5, (30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4) / LUNGE_S,
                (60 * u - 180 * u ** 2 + 120 * u ** 3) / LUNGE_S ** 2)

    def position(self, t: float) -> np.ndarray:
        return np.array([-1.2 + LUNGE_M * self._s(t)[0], 0.0, 1.0])

    def velocity(self, t: float) -> np.ndarray:
        return np.array([LUNGE_M * self._s(t)[1], 0.0, 0.0])

    def acceleration(self, t: float) -> np.ndarray:
        return np.array([LUNGE_M * self._s(t)[2], 0.0, 0.0])


def _lunge_errors(accel_input: bool, quat: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, horizontal error in m) of the robust EKF through the lunge: the paper cell's four anchors in
    round robin at 20 Hz (5 Hz each, as the simulator's tag ranges) and a tilted IMU at the tick rate."""
    tilt = (math.cos(0.15), math.sin(0.15), 0.0, 0.0)  # 17 deg about x: gravity is not on the sensor's z
    cfg = S.SynthConfig(duration_s=14.0, seed=3, range_sd_m=0.05, round_robin=True, imu_rate_hz=20.0,
                        imu_acc_sd_mps2=0.05, attitude_wxyz=tilt, imu_quat=quat, baro_sd_pa=0.5)
    cell = S.make_cell(S.PAPER_ANCHORS, offset_sd_m=0.02, range_sd_m=0.05)
    recs = S.generate(S.PAPER_ANCHORS, Lunge(), cfg)
    est = localize(S.sensor_records(recs), cell, RobustEkf(cell, RobustEkfParams(accel_input=accel_input)))
    t = np.array([e.t_ns for e in est]) * 1e-9
    return t, np.array([np.linalg.norm(e.p_m[:2] - Lunge().position(tt)[:2]) for e, tt in zip(est, t)])


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e ** 2)))


def test_the_acceleration_input_keeps_up_with_a_lunge():
    """Between one anchor's ranges (0.2 s apart) the damped constant-velocity model trails a hand that
    reaches 2.8 m/s within 0.4 s; the IMU's acceleration moves the prediction with it."""
    t, without = _lunge_errors(False)
    _, with_input = _lunge_errors(True)
    during = (t >= LUNGE_START_S) & (t <= LUNGE_START_S + 1.0)
    before = (t > 5.0) & (t < LUNGE_START_S)
    assert _rms(with_input[during]) < 0.75 * _rms(without[during])
    assert with_input[during].max() < 0.8 * without[during].max()
    # no drift while the hand is still: the bias is removed, the tilt taken out by the quaternion
    assert _rms(with_input[before]) <= 1.05 * _rms(without[before])


def test_without_an_attitude_quaternion_the_input_changes_nothing():
    """A log with acceleration but no attitude (the UTIL flight) runs exactly as without the option."""
    t0, off = _lunge_errors(False, quat=False)
    t1, on = _lunge_errors(True, quat=False)
    np.testing.assert_array_equal(t0, t1)
    np.testing.assert_array_equal(off, on)  # (NaN before the first fix, bit for bit after)


def _sample(t_s: float, acc_world: np.ndarray, q_wxyz=(1.0, 0.0, 0.0, 0.0)) -> ImuSample:
    """A sample whose specific force is `acc_world` + g e_z seen through attitude q (sensor -> world)."""
    f_world = np.asarray(acc_world, float) + np.array([0.0, 0.0, G_MPS2])
    f_sensor = S.quat_to_matrix(q_wxyz).T @ f_world
    return ImuSample(int(round(t_s * 1e9)), tuple(f_sensor), None, tuple(q_wxyz))


def test_the_input_is_world_frame_and_forgets_a_constant_bias():
    q = (math.cos(0.4), 0.0, 0.0, math.sin(0.4))  # 46 deg of yaw
    a = AccelInput(highpass_s=2.0)
    a.feed(_sample(0.0, np.zeros(3), q))
    a.feed(_sample(0.05, np.array([3.0, -1.0, 0.0]), q))
    np.testing.assert_allclose(a.value, [3.0, -1.0], atol=0.1)  # a pulse passes, in world axes
    bias = AccelInput(highpass_s=2.0)
    for k in range(400):  # 20 s of a constant 0.5 m/s^2 (an accelerometer bias at rest)
        bias.feed(_sample(0.05 * k, np.array([0.5, 0.0, 0.0]), q))
    assert np.abs(bias.value).max() < 1e-3
    none = AccelInput(highpass_s=2.0)
    none.feed(ImuSample(0, (0.0, 0.0, G_MPS2)))  # no quaternion: no world frame, no input
    assert none.value is None
