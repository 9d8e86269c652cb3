"""Scratch buffers for the float systems' cache entries, one way for all of them.

A compiled float path writes its results into arrays held by its cache
entry's value (never by the system). :func:`scratch_value` makes that value:
an ``AbstractValue`` holding named float arrays of fixed shapes, which Drake
clones (a deep copy) with the context.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from pydrake.common.value import AbstractValue

__all__ = ["scratch_value"]


def scratch_value(dtype=float, **shapes) -> AbstractValue:
    """An AbstractValue of a namespace whose fields are zero arrays of the given shapes.

    ``scratch_value(M=(6, 6), v=15)`` holds ``.M`` (6, 6) and ``.v`` (15,); use it as a cache entry's
    ``allocate``. ``dtype=object``: arrays of 0.0 entries, for an AutoDiffXd system's scratch.
    """
    return AbstractValue.Make(SimpleNamespace(**{name: np.full(shape, 0.0, dtype=dtype)
                                                 for name, shape in shapes.items()}))
