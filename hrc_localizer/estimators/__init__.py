"""The classical position estimators. Each is a small object owning only its state, with
`step(inputs: TickInputs) -> Estimate`; `ESTIMATORS` maps each `--method` name to its factory and a one-line
description. Every method, learned ones included, is made through `hrc_localizer.methods`."""
from __future__ import annotations

from typing import Callable, Protocol

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate
from hrc_localizer.frontend import TickInputs


class Estimator(Protocol):
    method: str

    def step(self, inputs: TickInputs) -> Estimate: ...


def _sgl(cell: Cell) -> Estimator:
    from hrc_localizer.estimators.sgl import SglEstimator
    return SglEstimator(cell)


def _wls(cell: Cell) -> Estimator:
    from hrc_localizer.estimators.wls import WlsEstimator
    return WlsEstimator(cell)


def _lskf(cell: Cell) -> Estimator:
    from hrc_localizer.estimators.lskf import LsKfEstimator
    return LsKfEstimator(cell)


def _robust(cell: Cell) -> Estimator:
    from hrc_localizer.estimators.robust_ekf import RobustEkf
    return RobustEkf(cell)


# name -> (factory, one-line description)
ESTIMATORS: dict[str, tuple[Callable[..., Estimator], str]] = {
    "sgl": (_sgl, "simplified geometric localisation (paper eq. 5-7, errata applied)"),
    "wls": (_wls, "weighted least squares (Gauss-Newton) at the fused height"),
    "lskf": (_lskf, "least-squares fixes filtered by a constant-velocity Kalman filter"),
    "robust-ekf": (_robust, "recommended non-learned: robust EKF fusing every range, barometer and IMU"),
}
