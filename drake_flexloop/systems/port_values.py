"""Reading a vector input port from a float system's hot path, without a copy.

``InputPort.Eval`` returns a fresh numpy copy of the port's value (about
3 us from Python); ``EvalBasicVector(context).get_value()`` returns a view
of the value Drake already holds (about 2 us). The compiled float paths of
the closed loop read their inputs with :func:`vector_value`; they only read
them, never write through the view, and never keep it past the callback.
"""

from __future__ import annotations

import numpy as np

__all__ = ["vector_value"]


def vector_value(port, context) -> np.ndarray:
    """A read-only view of the float vector input ``port``'s value in ``context`` (do not keep or modify it)."""
    return port.EvalBasicVector(context).get_value()
