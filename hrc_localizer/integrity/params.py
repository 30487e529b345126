"""Parameters of every integrity check, with units and the physics behind each default.

One frozen `IntegrityParams` holds a small frozen record per check; `docs/integrity.md` explains each
threshold and the measurements that chose it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

G_MPS2 = 9.80665
ISO_13855_HAND_SPEED_MPS = 2.0  # K = 2000 mm/s for a hand or arm approaching


@dataclass(frozen=True)
class VolumeParams:
    """Where a hand can be. With a box (the cell's `[room]`) only `gate_sigma` applies; without one the
    volume is the anchors' horizontal convex hull grown by `hull_margin_m`, between the lowest anchor minus
    and the highest anchor plus `vertical_margin_m`."""

    hull_margin_m: float = 1.5      # anchors stand at the cell's edge: the paper's room walls are 0.015-1.0 m
                                    # beyond its anchors; the real RCV flight goes 1.0 m beyond its anchor square
    vertical_margin_m: float = 2.5  # a floor-level anchor plane with a hand raised 2.5 m, or a ceiling plane
                                    # (anchors at <= 2.5-3 m) with a hand near the floor
    gate_sigma: float = 3.0         # an estimate this many (largest-axis) sd outside still counts as inside


@dataclass(frozen=True)
class StuckParams:
    """Bit-identical repeats. A value with white noise of sd `sigma`, reported with resolution `q << sigma`,
    repeats k times in a row with probability at most (q / (sqrt(2 pi) sigma))^(k-1) / sqrt(k) (the tag at
    rest, the worst case: motion makes repeats rarer). A run is stuck once that probability, multiplied
    over the streams that repeat together, falls below 10^`log10_p_max`."""

    log10_p_max: float = -9.0
    range_resolution_m: float = 0.01      # coarsest UWB report resolution supported (the RCV log: centimetres)
    range_noise_sd_m: float = 0.05        # lowest LOS range noise seen on real UWB (UTIL static: 0.051 m);
                                          # a cell anchor with a smaller calibrated sd uses its own
    acc_resolution_mps2: float = 16.0 * G_MPS2 / 32768   # JY901: +-16 g in int16
    acc_noise_sd_mps2: float = 0.013      # MPU-9250 (inside the JY901) 300 ug/sqrt(Hz) over a 20 Hz band
    pressure_resolution_pa: float = 1.0   # MS5611 compensated output: 0.01 mbar
    pressure_noise_sd_pa: float = 1.2     # MS5611 at OSR 4096 (its quietest setting): 0.012 mbar rms
    hand_speed_mps: float = ISO_13855_HAND_SPEED_MPS  # the covariance grows by this speed x the frozen time


@dataclass(frozen=True)
class RangeRejectParams:
    """Ranges the front end dropped as physically impossible (negative, zero, beyond the cell, NaN). Real UWB
    has 0.1-1 % such outliers, alone; most of a window of them means the ranging is broken."""

    window_s: float = 0.5
    min_count: int = 4          # this many impossible ranges in a row, or in the window ...
    lost_fraction: float = 0.5  # ... when they are at least this fraction of its ranges: lost


@dataclass(frozen=True)
class InnovationParams:
    """Short-side normalised residuals of the ranges against the estimate over a sliding window.

    NLOS only lengthens a range (positive, heavy-tailed bias), so a range *longer* than the estimate predicts
    is no evidence against it; a range shorter than predicted is. Each range contributes min(e, 0)^2 (clipped
    at `clip_sigma`^2, so that one gross short outlier cannot fail a window) with e = residual /
    sqrt(h P h^T + sd^2 + unmodelled_sd^2). Under the null the window sum is below a chi-square variable
    with Binomial(n, 1/2) degrees of freedom; its (1 - `alpha`) quantile is the bound."""

    window_s: float = 1.0
    alpha: float = 1e-6             # false-alarm probability of one window under white noise
    unmodelled_sd_m: float = 0.05   # real ranges also carry attitude-dependent biases (RCV: +-0.2-0.4 m for
                                    # seconds) and LOS means of -0.07 m (IIoT19) that no cell sd describes
    clip_sigma: float = 4.0
    min_ranges: int = 8             # fewer ranges in the window: not judged
    gross_sigma: float = 5.0        # a range this far short of the estimate is gross ...
    gross_fraction: float = 0.25    # ... and this fraction of the window's ranges gross short: lost
    long_window_s: float = 0.15     # the long side, over the reaction time T_r: NLOS lengthens some ranges,
    long_fraction: float = 0.5      # not this fraction of them by more than gross_sigma at once (clean
    long_min_ranges: int = 6        # simulated tasks and real logs: at most 0.36): degraded ...
    long_fraction_window: float = 0.35  # ... and this fraction over the whole window (clean: at most 0.19)
    long_hold_s: float = 0.5        # a long-side detection stands this long (until the window can take over)


@dataclass(frozen=True)
class ImuParams:
    """Values a JY901 on a hand cannot report."""

    acc_full_scale_mps2: float = 16.0 * G_MPS2   # the sensor's range: it cannot report more
    gyro_full_scale_radps: float = 34.9066      # 2000 deg/s
    full_scale_tolerance: float = 1e-3          # rounding of a full-scale reading
    hand_acc_max_mps2: float = 5.0 * G_MPS2     # a hand sustains less than ~5 g (impacts are shorter)
    hand_acc_window_s: float = 0.2              # "sustained": the mean |specific force| over this window
    quat_norm_tol: float = 0.01                 # int16 quaternion components are unit to ~1e-4


@dataclass(frozen=True)
class BaroParams:
    """Values a barometer in a room cannot report."""

    pressure_min_pa: float = 50_000.0   # ~5500 m above sea level: above any permanently used workplace
    pressure_max_pa: float = 110_000.0  # above the highest sea-level pressure ever recorded (108.4 kPa)
    height_allowance_m: float = 1.0     # a raw barometric height may stray this far outside the volume's
                                        # height range (10 x the 0.1 m sd of one raw MS5611 height)
    step_allowance_m: float = 1.0       # one sample may jump by this beyond what the motion allows (6 sigma
                                        # of the difference of two raw heights, plus door/ventilation steps)
    tag_speed_mps: float = ISO_13855_HAND_SPEED_MPS  # the tag barometer moves with the hand; the base stays
    jump_hold_s: float = 0.5            # a jump stands this long: until the referenced heights show it


@dataclass(frozen=True)
class BaroMotionParams:
    """The barometric height against the IMU's vertical motion (`baro_motion`). Measured on 40 s simulated
    runs of every scenario (seeds 11-12) and the real UTIL flight, over windows with at least `min_motion_m`
    of band-passed IMU motion: correct wiring -0.20..+0.97 correlation (gain -0.06..+1.7), swapped
    barometers -0.74..+0.32 (docs/integrity.md). Both limits must be crossed."""

    enabled: bool = True          # False: not run (recordings made before the check replay as they ran)
    band_tau_s: float = 2.0       # the band's high-pass (and the IMU's leaky integration) time constant
    smooth_tau_s: float = 0.3     # the band's low-pass: barometer noise (0.1 m per sample) out
    settle_s: float = 6.0         # the filters' start transient (3 band_tau_s) is not judged
    window_s: float = 20.0        # exponential window of the regression
    min_motion_m: float = 0.04    # rms of the IMU's band-passed vertical motion needed to judge (its own
                                  # noise and gravity leakage reach 0.02-0.03 m on a still hand)
    max_gain: float = -0.25       # the height's regression gain on the IMU's motion must be below this ...
    max_correlation: float = -0.5  # ... and the correlation below this: the height moves against the hand


@dataclass(frozen=True)
class HeightFitParams:
    """The ranges' own 3-D fix against the fused barometric height (`height_fit`)."""

    enabled: bool = True          # False: not run (recordings made before the check replay as they ran)
    max_range_age_s: float = 0.2  # ranges older than this at a tick are left out of its fix
    huber_k: float = 2.0          # NLOS ranges weigh linearly beyond k sd
    max_fix_sd_m: float = 0.3     # a fix with a larger vertical sd says nothing about the height
    window_s: float = 5.0
    min_epochs: int = 40          # informative fixes in the window needed to judge (2 s at 20 Hz)
    limit_m: float = 0.75         # the median disagreement that fails (real recordings reach 0.59 m clean)
    widen_above_m: float | None = 0.3  # below the limit, the disagreement beyond this widens the z variance
                                       #   (about the clean simulated extremes; docs/integrity.md); None: never


@dataclass(frozen=True)
class AnchorMapParams:
    """The ranges fitted per tick under the cell's anchor map and, while it is in doubt, under every pairwise
    swap of two anchors (each swapped range corrected with the offset of the anchor it is assumed to come from)."""

    window_s: float = 1.0
    min_epochs: int = 8            # fewer fixes in the window: not judged
    max_range_age_s: float = 0.2   # ranges older than this at a tick are left out of its fix
    huber_k: float = 3.0           # robust cost: NLOS outliers weigh linearly beyond k sigma
    alpha: float = 1e-3            # the cell's map must be inconsistent at this level (a mild bound: the
    min_improvement: float = 4.0   # real test is that a swap explains the ranges this many times better)
    ambiguity_ratio: float = 1.5   # swaps within this factor of the best are named with it
    hold_s: float = 5.0            # a wiring fault does not come and go: a detection is held this long
    startup_s: float = 2.0         # the swaps are fitted at every tick this long after the first fix
    max_swaps_per_tick: int = 14   # the swaps fitted per tick, in turn (bounds a tick's cost; 8 anchors: every 2nd tick)
    min_swap_epochs: int = 12      # a swap is judged on at least this many ticks (fewer gave false alarms: docs/integrity.md)


@dataclass(frozen=True)
class IntegrityParams:
    volume: VolumeParams = field(default_factory=VolumeParams)
    stuck: StuckParams = field(default_factory=StuckParams)
    range_reject: RangeRejectParams = field(default_factory=RangeRejectParams)
    innovation: InnovationParams = field(default_factory=InnovationParams)
    imu: ImuParams = field(default_factory=ImuParams)
    baro: BaroParams = field(default_factory=BaroParams)
    anchor_map: AnchorMapParams = field(default_factory=AnchorMapParams)
    baro_motion: BaroMotionParams = field(default_factory=BaroMotionParams)
    height_fit: HeightFitParams = field(default_factory=HeightFitParams)
    degraded_sd_add_m: float = 0.35  # a degraded estimate gets at least this sd added on every axis: the sd
                                     # above which robust-ekf itself calls an estimate degraded
