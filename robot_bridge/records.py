"""Records exchanged with robot_bridge: frozen dataclasses, units in the field names, time as int ns.

Array fields are copied to read-only float arrays on construction (``eq=False`` because numpy arrays do not
compare to a single bool). Construction never validates values: the monitor validates and answers bad
input with scale 0 and a reason, so a NaN must be representable here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

HAND_STATUSES = ("ok", "degraded", "lost")


def frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only in place, no copy: for a fresh float array its creator hands over and never
    writes again; the records below then share it instead of copying it."""
    a.setflags(write=False)
    return a


_F64 = np.dtype(np.float64)


def read_only(a, shape: tuple[int, ...] | None = None) -> np.ndarray:
    # An array this module froze (read-only float, owns its data, right shape) is shared, not copied: records
    # are passed on every millisecond (robot state -> monitor -> command).
    if (type(a) is np.ndarray and a.base is None and a.dtype is _F64 and not a.flags.writeable
            and (shape is None or a.shape == shape)):
        return a
    arr = np.array(a, dtype=float, copy=True)
    if shape is not None and arr.shape != shape:
        try:
            arr = arr.reshape(shape)
        except ValueError:
            pass  # keep the wrong shape; the monitor reports it instead of raising here
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class HandObservation:
    """A tracked hand in the world frame.

    t_ns: time the estimate refers to. p_m: (3,) position, m. cov_m2: (3, 3) position covariance, m^2.
    age_ns: age of the newest measurement behind the estimate at ``t_ns`` (0 for a fresh fix).
    status: "ok", "degraded" or "lost" (the estimator's own word).
    """

    t_ns: int
    p_m: np.ndarray
    cov_m2: np.ndarray
    age_ns: int = 0
    status: str = "ok"

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_m", read_only(self.p_m, (3,)))
        object.__setattr__(self, "cov_m2", read_only(self.cov_m2, (3, 3)))


@dataclass(frozen=True, eq=False)
class JointState:
    """Measured Panda arm state at ``t_ns``: q_rad (7,), dq_radps (7,), optional ddq_radps2 (7,)."""

    t_ns: int
    q_rad: np.ndarray
    dq_radps: np.ndarray
    ddq_radps2: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_rad", read_only(self.q_rad))
        object.__setattr__(self, "dq_radps", read_only(self.dq_radps))
        if self.ddq_radps2 is not None:
            object.__setattr__(self, "ddq_radps2", read_only(self.ddq_radps2))


@dataclass(frozen=True, eq=False)
class JointCommand:
    """One 1 kHz joint command: position, velocity and acceleration; ``mode`` says which player state made it
    ("hold", "play", "stopping", "stopped", "done")."""

    t_ns: int
    q_rad: np.ndarray
    dq_radps: np.ndarray
    ddq_radps2: np.ndarray
    mode: str = "play"

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_rad", read_only(self.q_rad))
        object.__setattr__(self, "dq_radps", read_only(self.dq_radps))
        object.__setattr__(self, "ddq_radps2", read_only(self.ddq_radps2))


_NAN3 = np.full(3, np.nan)


@dataclass(frozen=True, eq=False)
class SeparationResult:
    """Hand-to-robot separation at ``t_ns`` (world frame).

    distance_m: distance between the hand sphere and the judged robot capsule (negative = penetration): the
    closest one, or with Z_d sized along the normal (``MonitorParams.z_d_along``) the one whose distance
    minus its own Z_d is the smallest. protective_distance_m: ISO/TS 15066 S_p for the robot's current
    state. closest_link: name of the link carrying the judged capsule. witness_robot_m / witness_hand_m: (3,) closest points; normal: (3,) unit normal
    from the robot's to the hand's (the direction Z_d is sized along, ``MonitorParams.z_d_along``). approach_speed_mps:
    speed of the robot's witness point toward the hand (positive = approaching). stop_time_s / stop_distance_m:
    simulated jerk-limited stop from the current state (distance along the approach direction). z_d_m: hand
    position uncertainty term used (covariance + staleness growth). input_age_ms: hand input age at t_ns
    (sensing latency included). assumed_approach_speed_mps: the approach speed S_p was computed for, the
    fastest the robot can reach within the reaction time under the decision (>= approach_speed_mps).
    All-NaN distances mean the separation could not be computed (see the ScaleDecision reason).
    """

    t_ns: int
    distance_m: float
    protective_distance_m: float
    closest_link: str
    witness_robot_m: np.ndarray = field(default_factory=lambda: _NAN3)
    witness_hand_m: np.ndarray = field(default_factory=lambda: _NAN3)
    normal: np.ndarray = field(default_factory=lambda: _NAN3)
    approach_speed_mps: float = float("nan")
    stop_time_s: float = float("nan")
    stop_distance_m: float = float("nan")
    z_d_m: float = float("nan")
    input_age_ms: float = float("nan")
    assumed_approach_speed_mps: float = float("nan")

    def __post_init__(self) -> None:
        object.__setattr__(self, "witness_robot_m", read_only(self.witness_robot_m))
        object.__setattr__(self, "witness_hand_m", read_only(self.witness_hand_m))
        object.__setattr__(self, "normal", read_only(self.normal))

    def to_message(self) -> dict:
        """Fields of the MCAP topic ``/safety/separation`` (docs/formats.md section 5.2) plus extras."""
        return {
            "t_ns": int(self.t_ns),
            "distance_m": _f(self.distance_m),
            "protective_distance_m": _f(self.protective_distance_m),
            "closest_link": self.closest_link,
            "input_age_ms": _f(self.input_age_ms),
            "approach_speed_mps": _f(self.approach_speed_mps),
            "stop_time_s": _f(self.stop_time_s),
            "stop_distance_m": _f(self.stop_distance_m),
            "z_d_m": _f(self.z_d_m),
            "assumed_approach_speed_mps": _f(self.assumed_approach_speed_mps),
        }


@dataclass(frozen=True)
class ScaleDecision:
    """The one speed scale at ``t_ns``: scale in [0, 1] (fraction of the nominal trajectory speed) and the
    reason of the factor that set it (for example "clear", "ssm_speed_limit", "hand_stale")."""

    t_ns: int
    scale: float
    reason: str

    def to_message(self) -> dict:
        """Fields of the MCAP topic ``/safety/scale``."""
        return {"t_ns": int(self.t_ns), "scale": float(self.scale), "reason": self.reason}


@dataclass(frozen=True)
class StopEvent:
    """The decision went from a positive scale to 0 at ``t_ns``, for ``reason`` (the decision's reason)."""

    t_ns: int
    reason: str


def _f(x: float) -> float | None:
    # JSON has no NaN: a missing value is null.
    x = float(x)
    return x if np.isfinite(x) else None
