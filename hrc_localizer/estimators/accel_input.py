"""The IMU's horizontal acceleration as a control input of the robust EKF's prediction.

Without it the filter's motion model is a damped constant velocity with white-noise acceleration of at most
`accel_sd_moving_mps2` (2 m/s^2). A hand lunging at a robot reaches 1.9 m/s within about 0.1 s (some
20 m/s^2), so while the ranges are distrusted (two anchors behind the worker's body in the campaign's
`lunge` run 579) the filter trails the hand by 0.6-0.9 m, toward the robot: the worst direction. With the
attitude quaternion (the JY901 reports one) the accelerometer says how the hand moves, and the prediction
follows it whatever the ranges do.

The specific force is rotated into the world frame and gravity removed. The accelerometer bias (up to 0.05 g
per axis, FACTS' Table I) would integrate into a drifting velocity, so the input is high-passed: its
exponential mean over `highpass_s` is the bias estimate (a hand in a bounded workspace does not accelerate
one way for seconds; the bias rotates with the hand's yaw only slowly). Each sample holds until the next
(the IMU runs at the tick rate, 20 Hz): the prediction steps to every sample's time, then takes its value.
"""
from __future__ import annotations

import math

import numpy as np

from firmware_io.records import ImuSample
from hrc_localizer.height import specific_force_world


class AccelInput:
    """The current horizontal input acceleration (m/s^2, world x and y), None until a sample with an
    attitude quaternion arrived; samples without one are ignored (no world frame without attitude)."""

    def __init__(self, highpass_s: float) -> None:
        self.highpass_s = float(highpass_s)
        self.value: np.ndarray | None = None
        self._mean: np.ndarray | None = None  # the slow part of the world-frame acceleration: the bias
        self._last_ns: int | None = None

    def feed(self, s: ImuSample) -> None:
        if s.quat_wxyz is None:
            return
        a = specific_force_world(s)[:2]
        if self._mean is None:
            self._mean = a.copy()
        else:
            dt_s = (s.t_ns - self._last_ns) * 1e-9
            if dt_s > 0.0:
                self._mean += (1.0 - math.exp(-dt_s / self.highpass_s)) * (a - self._mean)
        self._last_ns = s.t_ns
        self.value = a - self._mean

