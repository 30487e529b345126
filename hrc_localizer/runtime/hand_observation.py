"""The localizer -> safety monitor contract: how one estimate and the sensors' health become the
`HandObservation` the monitor judges. A pure function, so the policy has one place and its own tests.

Policy (status is an output: it drives the monitor's speed scale):

* status: the estimator's word, made worse by the watchdog: the UWB stream stale or disconnected ->
  `lost`; an `ok` estimate while the IMU or a barometer is stale or disconnected, or while UWB arrives
  below its rate (`rate_low`) -> `degraded` (the monitor caps the scale);
* age: tick time minus the newest UWB range (the only absolute horizontal information); a hand never
  seen is `NEVER_SEEN_AGE_NS` old, far past any staleness budget, so the monitor stops the robot;
* position: the estimate's. A `lost` estimate without a finite position keeps the last finite one, or
  the centroid of the anchors before there was any (the monitor answers `hand_lost` with scale 0, never
  "no human in the cell"). Any other estimate without a finite position is passed on as it is, so the
  monitor's own check (`hand_position_invalid`, scale 0) fires: a filter that says `ok` about a NaN is
  broken, and nothing here may make it look sound. The covariance is always the estimate's.
"""
from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np

from robot_bridge.records import HandObservation

NEVER_SEEN_AGE_NS = 10_000_000_000  # 10 s: "never seen" ages past every staleness budget
_UNAVAILABLE = ("stale", "disconnected")
_SECONDARY_STREAMS = ("imu", "baro_tag", "baro_base")


class HandUpdate(NamedTuple):
    """The observation for the monitor and the last finite position to carry to the next tick (m)."""

    hand: HandObservation
    last_finite_p_m: np.ndarray | None


def hand_status(estimate_status: str, sensor_states: Mapping[str, str]) -> str:
    """The estimator's status word made worse by the watchdog's per-stream states (see module doc)."""
    uwb = sensor_states.get("uwb")
    if uwb in _UNAVAILABLE:
        return "lost"
    if estimate_status == "ok" and (uwb == "rate_low"
                                    or any(sensor_states.get(s) in _UNAVAILABLE for s in _SECONDARY_STREAMS)):
        return "degraded"
    return estimate_status


def hand_age_ns(t_ns: int, newest_range_ns: int | None) -> int:
    """How old the newest UWB range is at tick `t_ns` (ns); `NEVER_SEEN_AGE_NS` without any."""
    return NEVER_SEEN_AGE_NS if newest_range_ns is None else max(0, t_ns - newest_range_ns)


def hand_observation(t_ns: int, estimate, sensor_states: Mapping[str, str], newest_range_ns: int | None,
                     last_finite_p_m: np.ndarray | None, fallback_p_m: np.ndarray) -> HandUpdate:
    """The monitor's view of `estimate` (an `Estimate`) at tick `t_ns` (ns).

    sensor_states: watchdog state per stream ("uwb", "imu", "baro_tag", "baro_base"); newest_range_ns: time
    of the newest UWB range, None before the first; last_finite_p_m: the previous update's carried position;
    fallback_p_m: the position to report before any finite one (the anchors' centroid)."""
    p = np.asarray(estimate.p_m, dtype=float)
    status = hand_status(str(estimate.status), sensor_states)
    if np.isfinite(p).all():
        last_finite_p_m = p
    elif str(estimate.status) == "lost":
        p = last_finite_p_m if last_finite_p_m is not None else fallback_p_m
    hand = HandObservation(t_ns, p, estimate.cov_m2, age_ns=hand_age_ns(t_ns, newest_range_ns), status=status)
    return HandUpdate(hand, last_finite_p_m)
