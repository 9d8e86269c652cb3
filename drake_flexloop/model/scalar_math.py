"""Scalar-type-generic helpers: the same call on floats and on AutoDiffXd.

Code that runs inside a Drake system that gets linearised sees numpy object
arrays of ``pydrake.autodiffutils.AutoDiffXd``; ``np.linalg`` rejects those
and ``np.cos`` of a mixed float/AutoDiffXd array needs care. Every such
operation of the package lives here, once:

* :func:`wrap_angle`: an angle to (-pi, pi], shifting by a constant ``2 pi k``
  so that derivatives pass through unchanged (the kernel ``kernels.wrap``);
* :func:`values`: the float values of a float, complex or AutoDiffXd array;
* :func:`cos`, :func:`sin`, :func:`atan2`: elementwise, any scalar type;
* :func:`solve`, :func:`inv`: ``A^-1 B`` and ``A^-1`` (LAPACK for floats,
  ``pydrake.math.inv`` for AutoDiffXd).
"""

from __future__ import annotations

import math

import numpy as np
import pydrake.math as _dm
from pydrake.autodiffutils import AutoDiffXd

from drake_flexloop.model.kernels import generic, wrap

__all__ = ["wrap_angle", "values", "cos", "sin", "atan2", "solve", "inv", "is_object"]

_TWO_PI = 2.0 * math.pi


def is_object(*arrays) -> bool:
    """True if any argument is a numpy object array (AutoDiffXd entries)."""
    return any(np.asarray(a).dtype == object for a in arrays)


def wrap_angle(a):
    """Angle(s) ``a`` wrapped to (-pi, pi], rad: the kernel :func:`drake_flexloop.model.kernels.wrap`.

    ``a - 2 pi ceil((a - pi) / 2 pi)``. Accepts a Python float, an
    AutoDiffXd scalar, a float array or an object array of AutoDiffXd; for
    AutoDiffXd the shift ``2 pi k`` is a constant chosen from the value, so
    the derivatives are those of ``a``.
    """
    if isinstance(a, (float, int, np.floating)) and not isinstance(a, bool):
        return float(wrap(float(a)))
    if isinstance(a, AutoDiffXd):
        return generic(wrap)(a)
    a = np.asarray(a)
    if a.dtype == object:
        return generic(wrap)(a)
    return wrap(a.astype(float, copy=False)) if a.ndim else float(wrap(float(a)))


def values(x) -> np.ndarray:
    """Float values of a float, complex or AutoDiffXd array (real part of complex)."""
    x = np.asarray(x)
    if x.dtype == object:
        return np.array(
            [float(v.value()) if hasattr(v, "value") else float(np.real(v)) for v in x.ravel()]
        ).reshape(x.shape)
    return np.real(x).astype(float)


def cos(x):
    """cos for float arrays and for object arrays mixing floats and AutoDiffXd."""
    x = np.asarray(x)
    if x.dtype != object:
        return np.cos(x)
    return np.array([_dm.cos(v) for v in x.ravel()], dtype=object).reshape(x.shape)


def sin(x):
    """sin for float arrays and for object arrays mixing floats and AutoDiffXd."""
    x = np.asarray(x)
    if x.dtype != object:
        return np.sin(x)
    return np.array([_dm.sin(v) for v in x.ravel()], dtype=object).reshape(x.shape)


def atan2(y, x):
    """atan2 of two scalars of the same type (float or AutoDiffXd), rad."""
    if isinstance(y, AutoDiffXd) or isinstance(x, AutoDiffXd):
        return _dm.atan2(y, x)
    return np.arctan2(y, x)


def solve(A, B):
    """``A^-1 B`` for a square ``A``: LAPACK for floats, ``pydrake.math.inv`` for AutoDiffXd."""
    if is_object(A, B):
        return _dm.inv(A) @ B
    return np.linalg.solve(A, B)


def inv(A):
    """``A^-1``: LAPACK for floats, ``pydrake.math.inv`` for AutoDiffXd."""
    if is_object(A):
        return _dm.inv(A)
    return np.linalg.inv(A)
