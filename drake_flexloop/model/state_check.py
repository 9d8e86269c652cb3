"""The divergence guard's check of a loop state, compiled: finiteness and the largest link-tip deflection.

:mod:`drake_flexloop.experiments.guard` applies it to a run's state at each check; the compiled closed loop
(:mod:`drake_flexloop.systems.compiled_loop_steps`) to each of its steps.
"""

from __future__ import annotations

from drake_flexloop.model.kernels import kernel as _njit

__all__: list = []


@_njit
def _largest_tip_fraction(q_e, tips, inv_lengths):
    """(k, |v_k(l)| / l_k) of the link whose tip deflection is the largest fraction of its length.

    ``q_e`` (4N) in link order B1, B2, B4, B5; ``tips`` (4, N) the shape functions' tip values.
    """
    N = tips.shape[1]
    best_k, best = 0, -1.0
    for k in range(4):
        v = 0.0
        for i in range(N):
            v += q_e[k * N + i] * tips[k, i]
        f = abs(v) * inv_lengths[k]
        if f > best or f != f:  # a NaN wins, and trips the guard
            best_k, best = k, f
            if f != f:
                break
    return best_k, best


@_njit
def _state_check(x, start, tips, inv_lengths):
    """(x . x, k, f): the state's squared norm (not finite if any entry is not) and :func:`_largest_tip_fraction`
    of the q_e that starts at ``x[start]``, in one compiled call."""
    ss = 0.0
    for i in range(x.shape[0]):
        ss += x[i] * x[i]
    k, f = _largest_tip_fraction(x[start:start + 4 * tips.shape[1]], tips, inv_lengths)
    return ss, k, f
