"""`np.linalg.solve`, `inv` and `eigvalsh` for the tiny (2 x 2, 3 x 3) float64 matrices of a localizer tick.

NumPy's functions check and convert their arguments in Python before calling a LAPACK gufunc: about 2.5 us
a call, more than LAPACK takes for a 3 x 3, and a tick makes ~25 such calls. These call the same gufuncs
under the same floating-point error state, so the results are the same to the bit and a singular matrix
(a LAPACK failure) raises the same `LinAlgError`. They take float64 ndarrays only, with no check.
"""
from __future__ import annotations

import numpy as np
from numpy.linalg import LinAlgError, _umath_linalg


def _raise_singular(err, flag):
    raise LinAlgError("Singular matrix")


def _raise_eigenvalues_nonconvergence(err, flag):
    raise LinAlgError("Eigenvalues did not converge")


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`np.linalg.solve(a, b)` for an (n, n) `a` and an (n,) `b`, or stacked (..., n, n) and (..., n, k)."""
    gufunc = _umath_linalg.solve1 if b.ndim == 1 else _umath_linalg.solve
    with np.errstate(call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return gufunc(a, b, signature="dd->d")


def inv(a: np.ndarray) -> np.ndarray:
    """`np.linalg.inv(a)`."""
    with np.errstate(call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _umath_linalg.inv(a, signature="d->d")


def eigvalsh(a: np.ndarray) -> np.ndarray:
    """`np.linalg.eigvalsh(a)` (from the lower triangle), ascending."""
    with np.errstate(call=_raise_eigenvalues_nonconvergence, invalid="call", over="ignore", divide="ignore",
                     under="ignore"):
        return _umath_linalg.eigvalsh_lo(a, signature="d->d")
