"""The recommended estimator: the robust EKF supervised by a robust snapshot fix, and a learned model fused
at the output only while it can be vouched for.

**Do no harm** (`SnapshotSupervisor`). A filter can be persistently wrong where a per-epoch fix is not:
a still tag whose filter grew confident and gated out the ranges that would correct it, a long stretch of
one-sided errors the process model integrated. Every tick the supervisor computes the robust snapshot fix
(`wls.robust_gauss_newton` at the fused height: the current ranges only, so it cannot drift) and keeps an
exponential average (time constant `window_s`) of the horizontal disagreement d = fix - filter. When the
average disagreement is both statistically (squared Mahalanobis distance under the two covariances above
`trigger_chi2`) and practically (above `min_offset_m`) significant, the filter is re-anchored on the
averaged fix, its covariance widened by the disagreement, and the status says so. On the real logs we have
the averaged disagreement of a healthy filter stays below 0.05-0.13 m (99th percentile), so the supervisor
is an insurance that costs nothing where the filter is right. A cell calibrated by `calibrate` may carry a
covariance factor fitted on its calibration log (`[covariance]`, `hrc_localizer.covariance_fit`): the
supervisor's output covariance is multiplied by its square (except for a `lost` estimate, whose covariance
is a placeholder).

**A learned model that knows when it does not know** (`LearnedGuard`, `EkfWithLearned`). The network's
output is fused with the supervised filter's position by covariance intersection (consistent for any
correlation: the two see the same ranges)

    P^-1 = w P_f^-1 + (1 - w) P_n^-1,   p = P (w P_f^-1 p_f + (1 - w) P_n^-1 p_n),
    w = tr(P_n) / (tr(P_f) + tr(P_n))  (Niehsen 2002)

and the covariance reported admits the shift the network caused: P + d d^T (d = p - p_f). The
intersection is consistent only while the network's covariance is; out of its training without the guard
noticing (the near-field scenarios) it was not, and what then moves the estimate off the filter is the
network's error (`admitting_shift`)

only while the guard says the network is in its element:
- *inputs like its training*: the tag is in a part of the room the training windows covered (the
  manifest's `training_support` voxel counts; the filter's position, or the network's while the filter is
  in trouble and its own position may be off by decimetres), and every normalised range lies inside the
  training range of that input (the manifest's `input_ranges`, with a margin);
- *outputs like its validation*, judged only while the filter's own checks find it sound
  (`RobustEkf.healthy`: no NLOS-flagged anchor, no rejected range, innovation NIS not above 1.2): the
  squared Mahalanobis distance of the network's position from the filter's, under the sum of their
  covariances (the network's calibrated on held-out runs), within `gate_chi2_healthy` at every tick and
  below `disagree_mean_chi2` on average over `agreement_window_s`; the network is taken (at the start, and
  again after a fallback) only after a whole window with that mean below `reentry_mean_chi2` (at the start
  the filter's covariance is large enough to agree with anything). A filter in trouble (an anchor behind a
  body) may be the one that is off, so then only the loose per-tick `gate_chi2` applies: on the drill tasks
  the filter is in trouble on 36-78 % of the ticks and the network is right, on a clean synthetic circle the
  network is 0.48 m off and the filter is healthy throughout.
When a check fails the output is the filter's alone, with the reason in the status, for at least
`fallback_hold_s`. A check that the network's displacement follows the filter's was tried and dropped: it
refused a network that was right on the drill tasks wherever the filter lagged behind an NLOS episode. Fed
back into the filter state instead of fused at the output (tried: 21 % better on the simulated drill
tasks), an out-of-distribution network dragged the filter with it, after which every check against that
filter finds agreement; fused at the output the filter stays exactly what it is alone.

`hrc_localizer.methods` composes the recommended estimator from `recommended_model` (which model and why),
`recommended_method`, `recommended_description` and `build_recommended` below.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.robust_ekf import RobustEkf
from hrc_localizer.estimators.wls import WlsEstimator
from hrc_localizer.frontend import TickInputs

CHI2_2DOF_999 = 13.816   # 99.9 % quantile of chi-square, 2 degrees of freedom
TICK_S = 0.05            # the localiser's tick (20 Hz), for converting windows into tick counts
MAX_D2 = 1e6             # one tick's squared Mahalanobis distance enters the mean at most as this


def covariance_intersection(p1: np.ndarray, c1: np.ndarray, p2: np.ndarray, c2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1, t2 = float(np.trace(c1)), float(np.trace(c2))
    w = t2 / (t1 + t2)
    i1, i2 = np.linalg.inv(c1), np.linalg.inv(c2)
    cov = np.linalg.inv(w * i1 + (1.0 - w) * i2)
    return cov @ (w * i1 @ p1 + (1.0 - w) * i2 @ p2), cov


def _join(*reasons: str) -> str:
    return "; ".join(r for r in reasons if r)


# --- do no harm ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SupervisorParams:
    window_s: float = 2.0          # time constant of the averaged disagreement with the snapshot fix
    trigger_chi2: float = CHI2_2DOF_999  # statistical significance of the averaged disagreement
    min_offset_m: float = 0.15     # practical significance: a smaller averaged disagreement is left alone
    enabled: bool = True


class SnapshotSupervisor:
    """A filter with `reanchor_horizontal`, supervised by the robust snapshot fix (module docstring)."""

    def __init__(self, ekf: RobustEkf, params: SupervisorParams = SupervisorParams()) -> None:
        self.ekf = ekf
        self.p = params
        self.snapshot = WlsEstimator(ekf.cell, robust=True)
        self.method = f"{ekf.method}+snapshot"
        self.reanchors = 0
        self._reanchor_ns: int | None = None
        self._mean_d = np.zeros(2)
        self._mean_cov = np.zeros((2, 2))
        self._n = 0
        self._min_ticks = max(1, int(round(params.window_s / TICK_S)))
        self._mean_weight = 1.0 - math.exp(-TICK_S / params.window_s)  # of one tick in the averages
        fit = ekf.cell.covariance
        self._cov_scale = fit.factor * fit.factor if fit is not None and fit.factor != 1.0 else None

    def healthy(self, t_ns: int) -> bool:
        """The supervised filter's own health (`RobustEkf.healthy`), false for a window after a re-anchoring."""
        recent = self._reanchor_ns is not None and t_ns - self._reanchor_ns < self._min_ticks * TICK_S * 1e9
        return not recent and self.ekf.healthy(t_ns)

    def _forget(self) -> None:
        self._mean_d[:] = 0.0
        self._mean_cov[:] = 0.0
        self._n = 0

    def step(self, inputs: TickInputs) -> Estimate:
        e = self._supervised(inputs)
        if self._cov_scale is None or e.status is Status.LOST:
            return e
        return Estimate(e.t_ns, e.p_m, e.cov_m2 * self._cov_scale, e.status, e.method, e.reason)

    def _supervised(self, inputs: TickInputs) -> Estimate:
        e = self.ekf.step(inputs)
        fix = self.snapshot.step(inputs)
        if not self.p.enabled:
            return e
        if e.status is Status.LOST or fix.status is Status.LOST or not np.isfinite(fix.p_m).all():
            self._forget()
            return e
        w = self._mean_weight
        self._mean_d += w * ((fix.p_m[:2] - e.p_m[:2]) - self._mean_d)
        self._mean_cov += w * (fix.cov_m2[:2, :2] - self._mean_cov)
        self._n += 1
        if self._n < self._min_ticks:
            return e
        d = self._mean_d
        offset = float(np.hypot(d[0], d[1]))
        if offset < self.p.min_offset_m:
            return e
        sigma = e.cov_m2[:2, :2] + self._mean_cov
        if float(d @ np.linalg.solve(sigma, d)) <= self.p.trigger_chi2:
            return e
        # persistently away from what the current ranges say: re-anchor on the averaged fix, with a
        # covariance that admits the disagreement
        p_xy = e.p_m[:2] + d
        cov_xy = self._mean_cov + np.outer(d, d)
        self.ekf.reanchor_horizontal(inputs.t_ns, p_xy, cov_xy)
        self.reanchors += 1
        self._reanchor_ns = inputs.t_ns
        self._forget()
        p = e.p_m.copy()
        p[:2] = p_xy
        cov = e.cov_m2.copy()
        cov[:2, :] = 0.0
        cov[:, :2] = 0.0
        cov[:2, :2] = cov_xy
        cov[2, 2] = e.cov_m2[2, 2]
        note = (f"re-anchored on the snapshot fix: the filter was {offset:.2f} m from it "
                f"over the last {self.p.window_s:.0f} s")
        return Estimate(e.t_ns, p, cov, Status.DEGRADED, self.method, _join(e.reason, note))


# --- a learned model that knows when it does not know -----------------------------------------------------

@dataclass(frozen=True)
class GuardParams:
    gate_chi2: float = 16.27             # one tick's disagreement beyond this (chi-square 3 dof, 99.9 %): not used
    gate_chi2_healthy: float = 9.0       # ... beyond this (97 %) while the filter's own checks find it sound
    agreement_window_s: float = 1.0      # window of the mean disagreement
    disagree_mean_chi2: float = 9.0      # mean squared Mahalanobis distance above this (3 x its expectation
                                         # of 3 for honest covariances): the network is out of its element
    reentry_mean_chi2: float = 4.5       # ... below this (1.5 x) over a whole window: it may be used (again)
    fallback_hold_s: float = 1.0         # after a failed check, the filter alone for at least this long
    min_support: int = 10                # training windows near the tag's position needed to trust the net
    input_margin: float = 0.05           # normalised ranges may exceed the training range by this much


class LearnedGuard:
    """Decides per tick whether a learned model's output may be used (module docstring). `support` is the
    manifest's `training_support` ({"voxel_m": s, "origin_m": [..], "counts": {"i,j,k": n}}) and
    `input_ranges` its {"ranges_unit_min": [...], "ranges_unit_max": [...]}; either may be None for a
    model trained before they were recorded (that check is then not made, and `limits` says so)."""

    def __init__(self, support: dict | None, input_ranges: dict | None, anchor_ids, range_max_m: float,
                 params: GuardParams = GuardParams()) -> None:
        self.p = params
        self.support = support
        self.anchor_ids = tuple(anchor_ids)
        self.range_max_m = range_max_m
        self.lo = np.asarray(input_ranges["ranges_unit_min"], float) - params.input_margin if input_ranges else None
        self.hi = np.asarray(input_ranges["ranges_unit_max"], float) + params.input_margin if input_ranges else None
        # the support counts by integer voxel index: a key "i,j,k" is found by exactly the (i, j, k) it is
        # written from, so only keys in that form are kept (`_support_count` looks up 27 voxels per tick)
        self._support_origin_m = np.asarray(support["origin_m"]) if support is not None else None
        self._support_counts: dict[tuple[int, int, int], int] = {}
        for key, n in (support["counts"].items() if support is not None else ()):
            try:
                index = tuple(int(v) for v in key.split(","))
            except ValueError:
                continue
            if len(index) == 3 and key == f"{index[0]},{index[1]},{index[2]}":
                self._support_counts[index] = n
        self.unusual: list[str] = []  # the anchors whose range was outside the training range at the last check
        self._d2: list[float] = []
        self._window = max(1, int(round(params.agreement_window_s / TICK_S)))
        self._hold_until_ns: int | None = None
        self._hold_reason = ""
        self._in_use = False

    @property
    def limits(self) -> str:
        missing = [n for n, v in (("training support", self.support), ("input ranges", self.lo)) if v is None]
        return f"no {' or '.join(missing)} in the manifest: not checked" if missing else ""

    def _support_count(self, p_m: np.ndarray) -> int:
        if not np.isfinite(p_m).all():
            return 0  # no position: nowhere the network was trained
        i, j, k = np.floor((np.asarray(p_m) - self._support_origin_m) / self.support["voxel_m"]).astype(int).tolist()
        counts = self._support_counts
        total = 0
        for di in (-1, 0, 1):  # the voxel and its neighbours: a tag at a voxel's edge is not unlike training
            for dj in (-1, 0, 1):
                for dk in (-1, 0, 1):
                    total += counts.get((i + di, j + dj, k + dk), 0)
        return total

    def ranges_outside_training(self, inputs: TickInputs) -> list[str]:
        """The anchors whose latest range lies outside every range the network saw in training (beyond
        `input_margin`); [] without recorded input ranges."""
        if self.lo is None:
            return []
        return [a for i, a in enumerate(self.anchor_ids)
                if a in inputs.latest and not self.lo[i] <= inputs.latest[a].range_m / self.range_max_m <= self.hi[i]]

    def _input_problem(self, inputs: TickInputs, p_m: np.ndarray) -> str:
        self.unusual = bad = self.ranges_outside_training(inputs)
        if self.support is not None and self._support_count(p_m) < self.p.min_support:
            return "the tag is where the network was never trained"
        if bad:
            return f"ranges from {', '.join(bad)} outside the network's training range"
        return ""

    def check(self, inputs: TickInputs, f: Estimate, n: Estimate, filter_healthy: bool = False) -> tuple[bool, str]:
        """(use the network at this tick, why not). `filter_healthy`: the filter's own checks find nothing
        wrong (`RobustEkf.healthy`), so a disagreement is the network's: the tight gates apply. A filter in
        trouble (an anchor behind a body, rejected ranges) may be the one that is off, so only the loose
        per-tick gate and the input checks decide then."""
        t = inputs.t_ns
        diff = n.p_m - f.p_m
        try:
            d2 = float(diff @ np.linalg.solve(f.cov_m2 + n.cov_m2, diff))
        except np.linalg.LinAlgError:
            d2 = math.inf
        self._d2.append(d2 if filter_healthy else 0.0)  # the window judges the network against a sound filter only
        del self._d2[:-self._window]
        # where the tag is: the filter's position, unless the filter is in trouble (its position may then
        # be off by decimetres, into a part of the room the network never saw although the tag is not)
        problem = self._input_problem(inputs, f.p_m if filter_healthy else n.p_m)
        mean_d2 = float(np.mean(np.minimum(self._d2, MAX_D2))) if len(self._d2) == self._window else math.inf
        if not problem and len(self._d2) == self._window and mean_d2 > self.p.disagree_mean_chi2:
            problem = (f"the network disagrees with the filter beyond its calibrated variance "
                       f"over {self.p.agreement_window_s:.0f} s")
        if problem:
            self._hold_until_ns = t + int(self.p.fallback_hold_s * 1e9)
            self._hold_reason = problem
            return False, problem
        if self._hold_until_ns is not None and t < self._hold_until_ns:
            return False, self._hold_reason
        # (re-)entry only after a whole window of agreement: at the start the filter's covariance is
        # large enough to agree with anything, and after a fallback the network must earn its way back
        entry = self.p.disagree_mean_chi2 if self._in_use else self.p.reentry_mean_chi2
        if mean_d2 > entry:
            self._in_use = False
            return False, f"waiting for {self.p.agreement_window_s:.0f} s of agreement with the filter"
        if d2 > (self.p.gate_chi2_healthy if filter_healthy else self.p.gate_chi2):
            return False, "output disagrees with the filter at this tick"
        self._in_use = True
        return True, ""


@dataclass(frozen=True)
class FusionParams:
    """How the fused estimate's uncertainty is reported.

    protection_covariance: give the estimate a protection covariance (`Estimate.protection_cov_m2`, what
    the monitor sizes Z_d from; the estimate's own covariance, the honest spread whose ellipse coverage
    the benchmarks score, stays as it is) that covers both opinions:
    - where the network is fused: no smaller on its largest axis than the filter's own covariance about
      the fused point, P_f + d d^T (d = p - p_f). The network sees the same ranges as the filter and its
      covariance is the mean of its validation residuals; where a range is biased (an anchor behind the
      body) both are pulled the same way, the network by more than its mean says (task3 of held-out
      seeds 101-103: 0.2-0.26 m off with a 4.3 cm sd, the filter 0.2 m off with a 0.1 m sd), and the
      intersection trusts the network's sd. The filter's covariance is the one checked online (NIS,
      NLOS flags);
    - where the guard refuses the network: P_f + d d^T with d = p_n - p_f, the disagreement. A refused
      second opinion is still doubt: on held-out seeds 104-113 the filter alone was 0.3-0.6 m off with a
      0.11 m sd in task1 while the network it refused was within 0.05-0.1 m.
    On by default since its 10^4-run campaign with the acceleration input
    (docs/campaign-evidence/nearfield-10k-protection/)."""

    protection_covariance: bool = True


def _largest_eigenvalue(cov_m2: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(cov_m2)[-1])


class EkfWithLearned:
    """The supervised robust EKF with a learned model fused at the output under `LearnedGuard`."""

    def __init__(self, ekf, learned, guard: LearnedGuard | None = None, gate_chi2: float | None = None,
                 params: FusionParams = FusionParams()) -> None:
        self.ekf = ekf
        self.learned = learned
        self.params = params
        if guard is None:
            guard_params = GuardParams() if gate_chi2 is None else GuardParams(gate_chi2=gate_chi2)
            guard = guard_for(learned, guard_params)
        self.guard = guard
        self.method = f"{ekf.method}+{learned.method}"
        self.fallback_ticks = 0
        self._unusual: tuple[int, str] | None = None  # (until t_ns, anchors) of the newest unusual range

    def _unusual_ranges(self, t_ns: int) -> str:
        """The anchors of a range outside everything the network saw in training, at this tick or within
        the guard's fallback hold after one ("" if none). Such a range is doubt about the filter too: the
        status-ok errors beyond Z_d of the uncertainty calibration's runs came, all but one episode, with a
        metal NLOS burst that made one, and no clean run makes one (docs/localizer.md)."""
        bad = self.guard.unusual  # of this tick: check() has just looked
        if bad:
            self._unusual = (t_ns + int(self.guard.p.fallback_hold_s * 1e9), ", ".join(bad))
        if self._unusual is not None and t_ns < self._unusual[0]:
            return self._unusual[1]
        return ""

    def step(self, inputs: TickInputs) -> Estimate:
        g = self.learned.step(inputs)
        e = self.ekf.step(inputs)
        if (e.status is Status.LOST or g.status is Status.LOST or not np.isfinite(g.p_m).all()
                or not np.isfinite(e.p_m).all()):
            return Estimate(e.t_ns, e.p_m, e.cov_m2, e.status, self.method, e.reason)
        healthy = getattr(self.ekf, "healthy", None)
        use, why = self.guard.check(inputs, e, g, bool(healthy and healthy(inputs.t_ns)))
        protect = self.params.protection_covariance
        if not use:
            self.fallback_ticks += 1
            note = f"{self.learned.method} not used: {why}"
            status = e.status
            unusual = self._unusual_ranges(inputs.t_ns)
            if unusual and status is Status.OK:
                status = Status.DEGRADED
                note = _join(note, f"a range from {unusual} unlike any in this cell's training: NLOS?")
            protection = admitting_shift(e.cov_m2, g.p_m, e.p_m) if protect else None  # the refused opinion too
            return Estimate(e.t_ns, e.p_m, e.cov_m2, status, self.method, _join(e.reason, note), protection)
        p, cov = covariance_intersection(e.p_m, e.cov_m2, g.p_m, g.cov_m2)
        cov = admitting_shift(cov, p, e.p_m)
        protection = None
        if protect:
            filter_about_p = admitting_shift(e.cov_m2, p, e.p_m)
            if _largest_eigenvalue(filter_about_p) > _largest_eigenvalue(cov):
                protection = filter_about_p
        return Estimate(e.t_ns, p, cov, e.status, self.method, e.reason, protection)


def admitting_shift(cov_m2: np.ndarray, p_m: np.ndarray, filter_p_m: np.ndarray) -> np.ndarray:
    """The fused covariance (m^2) widened along the shift d = p - p_f the network caused: cov + d d^T.

    Covariance intersection alone held the near-field scenarios, which the network never saw and its guard
    did not recognise, at a sigma of 46 mm while the network pulled the estimate off a filter that was right
    (RMSE 0.105-0.148 m fused against 0.095-0.120 m alone): 2-10 % of monitor ticks had the true hand
    outside Z_d (seeds 1001-1004; with this, 0-0.5 %). The filter's own covariance about the fused point
    (P_f + d d^T) covered them too but over-covered the drill tasks, where the network is right (95 %
    ellipse coverage 0.991; with this 0.953, docs/localizer.md)."""
    d = np.asarray(p_m, dtype=float) - np.asarray(filter_p_m, dtype=float)
    return np.asarray(cov_m2, dtype=float) + np.outer(d, d)


def guard_for(learned, params: GuardParams = GuardParams()) -> LearnedGuard:
    """The guard of a learned estimator from its manifest (a stand-in without one gets the output checks)."""
    manifest = getattr(getattr(learned, "model", None), "manifest", None)
    if manifest is None:
        return LearnedGuard(None, None, (), 1.0, params)
    return LearnedGuard(manifest.training_support, manifest.input_ranges, manifest.anchor_ids,
                        manifest.normalization.range_max_m, params)
