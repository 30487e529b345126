"""Position estimators. Each is a small object owning only its state, with
`step(inputs: TickInputs) -> Estimate`; `make_estimator(name, cell)` builds one by its `--method` name."""
from __future__ import annotations

from typing import Callable, Protocol

from hrc_localizer.cell import Cell
from hrc_localizer.errors import InputError
from hrc_localizer.estimate import Estimate
from hrc_localizer.frontend import TickInputs


class Estimator(Protocol):
    method: str

    def step(self, inputs: TickInputs) -> Estimate: ...


def _sgl(cell: Cell, **kw) -> Estimator:
    from hrc_localizer.estimators.sgl import SglEstimator
    return SglEstimator(cell)


def _wls(cell: Cell, **kw) -> Estimator:
    from hrc_localizer.estimators.wls import WlsEstimator
    return WlsEstimator(cell)


def _lskf(cell: Cell, **kw) -> Estimator:
    from hrc_localizer.estimators.lskf import LsKfEstimator
    return LsKfEstimator(cell)


def _robust(cell: Cell, **kw) -> Estimator:
    from hrc_localizer.estimators.robust_ekf import RobustEkf
    return RobustEkf(cell)


# name -> (factory, one-line description); learned methods register themselves in hrc_localizer.learned
ESTIMATORS: dict[str, tuple[Callable[..., Estimator], str]] = {
    "sgl": (_sgl, "simplified geometric localisation (paper eq. 5-7, errata applied)"),
    "wls": (_wls, "weighted least squares (Gauss-Newton) at the fused height"),
    "lskf": (_lskf, "least-squares fixes filtered by a constant-velocity Kalman filter"),
    "robust-ekf": (_robust, "recommended non-learned: robust EKF fusing every range, barometer and IMU"),
}


def make_estimator(name: str, cell: Cell, **kwargs) -> Estimator:
    if name not in ESTIMATORS:
        raise InputError(f"unknown method '{name}' (choose from {', '.join(ESTIMATORS)})")
    return ESTIMATORS[name][0](cell, **kwargs)


def _register_learned() -> None:
    try:
        from hrc_localizer.learned import register
    except ImportError:  # a build without the learned package: the classical methods only
        return
    register(ESTIMATORS)


_register_learned()
