"""A small, seeded test-data generator for the localizer tests (not the product simulator).

Given anchor positions and a smooth truth trajectory (analytic position, velocity and acceleration), it
produces the time-ordered firmware_io records a real tag would: `RangeFrame` (synchronous: every anchor in
one frame, or round-robin: one anchor per frame), `BaroSample` for the tag and the base barometer,
`ImuSample` (specific force in the sensor frame = R^T (a + g e_z)) and `TruthSample`.

Every imperfection is opt-in and seeded: Gaussian range noise, a positive (exponential) NLOS bias, gross
outliers, random dropouts, anchor outage windows, constant per-anchor range offsets, barometer white noise
and a common drift of the reference pressure. With everything left at its default the data are exactly
consistent: a range is the Euclidean distance at its own timestamp, a pressure is `height_to_pressure_pa`
of the true height.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from firmware_io.records import BaroSample, ImuSample, RangeFrame, SensorRecord, TruthSample
from hrc_localizer.cell import Anchor, BarometerConfig, Cell
from hrc_localizer.height import G_MPS2, P0_PA, height_to_pressure_pa

Vec3 = tuple[float, float, float]

# The paper's cell: a 4.97 m square, anchors coplanar at 1.914 m, base barometer at the anchors' height.
PAPER_ANCHORS: dict[str, Vec3] = {
    "A": (-2.485, -2.485, 1.914), "B": (2.485, -2.485, 1.914),
    "C": (2.485, 2.485, 1.914), "D": (-2.485, 2.485, 1.914),
}
PAPER_BASE_HEIGHT_M = 1.914
# The minimal paper cell file of docs/formats.md section 1.
PAPER_CELL_TOML = """name = "paper-lab"
[anchors.A]
position_m = [-2.485, -2.485, 1.914]
[anchors.B]
position_m = [2.485, -2.485, 1.914]
[anchors.C]
position_m = [2.485, 2.485, 1.914]
[anchors.D]
position_m = [-2.485, 2.485, 1.914]
[barometer]
base_height_m = 1.914
[room]
min_m = [-3.5, -2.5, 0.0]
max_m = [3.5, 2.5, 2.6]
"""
# A non-coplanar layout: every anchor at its own height.
MIXED_ANCHORS: dict[str, Vec3] = {
    "A": (-2.5, -2.4, 0.3), "B": (2.6, -2.5, 2.4), "C": (2.4, 2.6, 0.5), "D": (-2.5, 2.5, 2.6),
}


def make_cell(anchors: Mapping[str, Sequence[float]], *, base_height_m: float | None = PAPER_BASE_HEIGHT_M,
              start_height_m: float | None = None, offsets_m: Mapping[str, float] | None = None,
              range_sd_m: float | None = None, offset_sd_m: float | None = None, name: str = "synth") -> Cell:
    """A cell for these anchors. `offset_sd_m` says the offsets are calibrated to that sd (None: uncalibrated)."""
    offsets_m = offsets_m or {}
    kw = {} if range_sd_m is None else {"range_sd_m": range_sd_m}
    kw["range_offset_sd_m"] = offset_sd_m
    return Cell(name=name, anchors=tuple(Anchor(k, tuple(float(x) for x in v), offsets_m.get(k, 0.0), **kw)
                                         for k, v in anchors.items()),
                barometer=BarometerConfig(base_height_m, start_height_m), source="<synth>")


# --- trajectories --------------------------------------------------------------------------------------

class Trajectory:
    """A smooth truth trajectory with analytic derivatives (world frame, metres, seconds)."""

    def position(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def velocity(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def acceleration(self, t: float) -> np.ndarray:
        raise NotImplementedError


@dataclass(frozen=True)
class Harmonic(Trajectory):
    """p_k(t) = centre_k + amp_k sin(2 pi t / period_k + phase_k) per axis. amp 0 gives a static tag;
    equal x/y periods with phases pi/2 and 0 give a circle."""

    centre: Vec3
    amp: Vec3 = (0.0, 0.0, 0.0)
    period_s: Vec3 = (1.0, 1.0, 1.0)
    phase: Vec3 = (0.0, 0.0, 0.0)

    def _w(self) -> np.ndarray:
        return 2 * math.pi / np.asarray(self.period_s, dtype=float)

    def position(self, t: float) -> np.ndarray:
        return np.asarray(self.centre, float) + np.asarray(self.amp, float) * np.sin(self._w() * t + np.asarray(self.phase))

    def velocity(self, t: float) -> np.ndarray:
        w = self._w()
        return np.asarray(self.amp, float) * w * np.cos(w * t + np.asarray(self.phase))

    def acceleration(self, t: float) -> np.ndarray:
        w = self._w()
        return -np.asarray(self.amp, float) * w * w * np.sin(w * t + np.asarray(self.phase))


def static(p: Sequence[float]) -> Harmonic:
    return Harmonic(tuple(float(x) for x in p))


def circle(centre: Sequence[float], radius_m: float, period_s: float, z_amp_m: float = 0.0,
           z_period_s: float = 10.0) -> Harmonic:
    return Harmonic(tuple(float(x) for x in centre), (radius_m, radius_m, z_amp_m),
                    (period_s, period_s, z_period_s), (math.pi / 2, 0.0, 0.0))


@dataclass(frozen=True)
class Jump(Trajectory):
    """`base` displaced by `offset_m` from `t_jump_s` on (a teleport: the IMU does not see it)."""

    base: Trajectory
    t_jump_s: float
    offset_m: Vec3

    def position(self, t: float) -> np.ndarray:
        p = self.base.position(t)
        return p + np.asarray(self.offset_m) if t >= self.t_jump_s else p

    def velocity(self, t: float) -> np.ndarray:
        return self.base.velocity(t)

    def acceleration(self, t: float) -> np.ndarray:
        return self.base.acceleration(t)


@dataclass(frozen=True)
class StillThen(Trajectory):
    """At `still_m` until `still_s`, then blended into `then` over `blend_s` (a smoothstep), then `then`."""

    still_m: Vec3
    still_s: float
    then: Trajectory
    blend_s: float = 3.0

    def _weights(self, t: float) -> tuple[float, float, float]:
        """Blend weight b and its first two time derivatives."""
        u = (t - self.still_s) / self.blend_s
        if u <= 0.0 or u >= 1.0:
            return (0.0 if u <= 0.0 else 1.0), 0.0, 0.0
        return u * u * (3 - 2 * u), 6 * u * (1 - u) / self.blend_s, (6 - 12 * u) / self.blend_s ** 2

    def position(self, t: float) -> np.ndarray:
        b, _, _ = self._weights(t)
        return (1 - b) * np.asarray(self.still_m, float) + b * self.then.position(t)

    def velocity(self, t: float) -> np.ndarray:
        b, db, _ = self._weights(t)
        return db * (self.then.position(t) - np.asarray(self.still_m, float)) + b * self.then.velocity(t)

    def acceleration(self, t: float) -> np.ndarray:
        b, db, ddb = self._weights(t)
        d = self.then.position(t) - np.asarray(self.still_m, float)
        return ddb * d + 2 * db * self.then.velocity(t) + b * self.then.acceleration(t)


# --- generator --------------------------------------------------------------------------------------------

@dataclass
class SynthConfig:
    duration_s: float = 20.0
    seed: int = 0
    # UWB
    range_rate_hz: float = 20.0          # frames per second
    round_robin: bool = False            # one anchor per frame, cycling, instead of all anchors per frame
    range_sd_m: float = 0.0              # white range noise
    range_corr_sd_m: float = 0.0         # time-correlated range error per anchor (multipath: first-order
    range_corr_tau_s: float = 2.0        # Gauss-Markov with this sd and correlation time)
    nlos_prob: float = 0.0               # probability that a range carries a positive NLOS bias
    nlos_mean_m: float = 0.5             # mean of the exponential NLOS bias
    outlier_prob: float = 0.0            # gross outliers: uniformly distributed in [0, 2 * true + 5] m
    dropout_prob: float = 0.0            # a range is missing from its frame
    offsets_m: Mapping[str, float] = field(default_factory=dict)    # added to every raw range
    outages: Mapping[str, Sequence[tuple[float, float]]] = field(default_factory=dict)  # id -> [(t0, t1)]
    ranges_until_s: float | None = None  # no range at or after this time
    rssi: bool = False
    # barometers
    baro: str | None = "dual"            # "dual" (tag + base), "tag" (tag only) or None
    base_height_m: float = PAPER_BASE_HEIGHT_M
    baro_rate_hz: float = 20.0
    baro_sd_pa: float = 0.0
    drift_pa: Callable[[float], float] | None = None  # common change of the reference pressure (Pa) at t
    baro_temp_c: float | None = None     # temperature in the samples (None: none; the air is the standard atmosphere)
    # IMU
    imu_rate_hz: float | None = 100.0
    imu_acc_sd_mps2: float = 0.0
    imu_gyro_sd_radps: float = 0.0
    attitude_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # fixed sensor -> world
    imu_quat: bool = False               # put the attitude into the samples
    # truth
    truth_rate_hz: float | None = 100.0


def quat_to_matrix(q: Sequence[float]) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _times_ns(rate_hz: float, duration_s: float, phase_ns: int = 0) -> list[int]:
    period = int(round(1e9 / rate_hz))
    n = int(math.floor(duration_s * rate_hz + 1e-9))
    return [phase_ns + k * period for k in range(n + 1) if phase_ns + k * period <= duration_s * 1e9]


def generate(anchors: Mapping[str, Sequence[float]], trajectory: Trajectory,
             config: SynthConfig = SynthConfig()) -> list[SensorRecord]:
    """Time-ordered records (truth included). Anchor ids in `anchors` order."""
    c = config
    rng = np.random.default_rng(c.seed)
    ids = list(anchors)
    pos = {k: np.asarray(v, dtype=float) for k, v in anchors.items()}
    out: list[tuple[int, int, SensorRecord]] = []  # (t_ns, kind order, record)

    corr = {a: c.range_corr_sd_m * float(rng.normal()) for a in ids}
    last_t: float | None = None

    def in_outage(a: str, t: float) -> bool:
        return any(t0 <= t < t1 for t0, t1 in c.outages.get(a, ()))

    # ranges
    for k, t_ns in enumerate(_times_ns(c.range_rate_hz, c.duration_s)):
        t = t_ns * 1e-9
        if c.ranges_until_s is not None and t >= c.ranges_until_s:
            break
        p = trajectory.position(t)
        if last_t is not None and c.range_corr_sd_m > 0.0:
            phi = math.exp(-(t - last_t) / c.range_corr_tau_s)
            for a in ids:
                corr[a] = phi * corr[a] + c.range_corr_sd_m * math.sqrt(1 - phi * phi) * float(rng.normal())
        last_t = t
        chosen = [ids[k % len(ids)]] if c.round_robin else ids
        ranges, rssi = {}, {}
        for a in chosen:
            # draw every random number every time so that a config change does not reshuffle the rest
            noise = rng.normal(0.0, 1.0)
            nlos = rng.random() < c.nlos_prob
            nlos_bias = rng.exponential(c.nlos_mean_m)
            outlier = rng.random() < c.outlier_prob
            outlier_u = rng.random()
            drop = rng.random() < c.dropout_prob
            if drop or in_outage(a, t):
                continue
            true = float(np.linalg.norm(p - pos[a]))
            r = true + c.offsets_m.get(a, 0.0) + c.range_sd_m * noise + corr[a] + (nlos_bias if nlos else 0.0)
            if outlier:
                r = outlier_u * (2 * true + 5.0)
            ranges[a] = r
            if c.rssi:
                rssi[a] = -80.0 - (10.0 if nlos else 0.0) + float(rng.normal(0.0, 1.0))
        if ranges:
            out.append((t_ns, 0, RangeFrame(t_ns, ranges, rssi)))

    # barometers: the reference pressure P0 + drift(t) is common to both (weather, ventilation)
    if c.baro is not None:
        phase = int(round(0.5e9 / c.baro_rate_hz))  # between range frames
        for t_ns in _times_ns(c.baro_rate_hz, c.duration_s, phase):
            t = t_ns * 1e-9
            p0 = P0_PA + (c.drift_pa(t) if c.drift_pa is not None else 0.0)
            z = float(trajectory.position(t)[2])
            n_tag, n_base = rng.normal(0.0, 1.0, 2)
            out.append((t_ns, 1, BaroSample(t_ns, "tag", float(height_to_pressure_pa(z, p0) + c.baro_sd_pa * n_tag), c.baro_temp_c)))
            if c.baro == "dual":
                out.append((t_ns, 2, BaroSample(t_ns, "base", float(height_to_pressure_pa(c.base_height_m, p0)
                                                      + c.baro_sd_pa * n_base), c.baro_temp_c)))

    # IMU
    if c.imu_rate_hz is not None:
        rot = quat_to_matrix(c.attitude_wxyz)
        q = tuple(float(v) for v in np.asarray(c.attitude_wxyz) / np.linalg.norm(c.attitude_wxyz))
        for t_ns in _times_ns(c.imu_rate_hz, c.duration_s):
            t = t_ns * 1e-9
            f_world = trajectory.acceleration(t) + np.array([0.0, 0.0, G_MPS2])
            f = rot.T @ f_world + c.imu_acc_sd_mps2 * rng.normal(0.0, 1.0, 3)
            g = c.imu_gyro_sd_radps * rng.normal(0.0, 1.0, 3)
            out.append((t_ns, 3, ImuSample(t_ns, tuple(float(v) for v in f), tuple(float(v) for v in g),
                                           q if c.imu_quat else None)))

    # truth
    if c.truth_rate_hz is not None:
        for t_ns in _times_ns(c.truth_rate_hz, c.duration_s):
            out.append((t_ns, 4, TruthSample(t_ns, tuple(float(v) for v in trajectory.position(t_ns * 1e-9)))))

    out.sort(key=lambda e: (e[0], e[1]))
    return [r for _, _, r in out]


def sensor_records(records: Sequence[SensorRecord]) -> list[SensorRecord]:
    return [r for r in records if not isinstance(r, TruthSample)]


def truth_arrays(records: Sequence[SensorRecord]) -> tuple[np.ndarray, np.ndarray]:
    rows = [r for r in records if isinstance(r, TruthSample)]
    return (np.array([r.t_ns for r in rows], dtype=np.int64), np.array([r.p_m for r in rows], float).reshape(-1, 3))


def position_errors(estimates, trajectory: Trajectory) -> np.ndarray:
    """(N,) 3D error of each estimate against the analytic truth at its tick time (NaN without position)."""
    return np.array([float(np.linalg.norm(np.asarray(e.p_m) - trajectory.position(e.t_ns * 1e-9))) for e in estimates])
