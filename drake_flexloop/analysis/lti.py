"""Linear time-invariant tools for the passivity analysis: modal form, minimal realisation, modal damping.

Drake's ``Linearize`` of a plant at rest returns a state-space model
``(A, B, C, D)`` that carries, besides G(s) of eq. (29), parts that the
input-output map does not see: the loop-closure stabilisation modes
(Baumgarte, a double pole at ``-alpha`` per constraint, uncontrollable from
the torques), the rigid positions (unobservable from a rate output) and,
with redundant actuation, directions no input reaches. The positive-real
tests need a minimal realisation. This module computes it *by spectral
blocks*:

1. :func:`modal_decomposition` block-diagonalises ``A`` by clusters of
   eigenvalues (a cluster: eigenvalues within ``cluster_tol`` of each other,
   a complex one together with its conjugate). It splits one cluster off at
   a time with a reordered real Schur form and a Sylvester equation
   (Bavely-Stewart), so defective clusters (the Jordan blocks of the rigid
   modes at s = 0 and of the critically damped Baumgarte modes at
   ``-alpha``) are handled without eigenvectors. Each block basis is
   re-orthonormalised.
2. :func:`minimal_realization` reduces each block to its controllable and
   observable part (SVD of the block's controllability matrix, then of the
   observability matrix of the controllable part), with rank thresholds
   ``rtol ||F_k|| ||B||`` and ``rtol ||C|| ||E_k||`` relative to the *whole*
   system, so that a block that no input reaches (``F_k B`` of the size of
   the rounding errors) is dropped even though it is small in every
   direction. Blocks have disjoint spectra, so the sum of minimal blocks is
   minimal.

The result, a :class:`ModalRealization`, is block diagonal: poles, residues
and frequency responses come per block, and :func:`add_modal_damping` adds
``2 zeta omega etadot`` to each undamped second-order mode.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

__all__ = [
    "StateSpace",
    "ModeBlock",
    "ModalRealization",
    "modal_decomposition",
    "minimal_realization",
    "add_modal_damping",
    "DEFAULT_RTOL",
]

#: Default relative rank threshold of the minimal realisation. Drake's
#: AutoDiff linearisation is exact to rounding (~1e-16 relative per
#: operation); the block transformations amplify that by their condition
#: numbers (~1e3 here), so parts below 1e-10 of the system's scale are
#: rounding, while the weakest genuine modes of the rig are above 1e-7.
DEFAULT_RTOL = 1e-10


def _as2d(x, name):
    a = np.atleast_2d(np.asarray(x, dtype=float))
    if a.ndim != 2 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 2-D array")
    return a


def norm2(X) -> float:
    """The spectral norm ||X||_2 of a matrix (0 for an empty one): ``np.linalg.norm(X, 2)``, the same
    number (its largest singular value), without that function's axis handling, a third of its cost on the
    3 x 3 matrices of the passivity tests."""
    X = np.asarray(X)
    if X.ndim != 2:
        raise ValueError(f"norm2 takes a matrix; got an array of shape {X.shape}")
    return float(np.linalg.svd(X, compute_uv=False)[0]) if X.size else 0.0


@dataclass(frozen=True, eq=False)
class StateSpace:
    """A continuous-time state-space model ``xdot = A x + B u``, ``y = C x + D u``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self):
        A = np.asarray(self.A, dtype=float).reshape(np.shape(self.A) if np.size(self.A) else (0, 0))
        n = A.shape[0]
        D = _as2d(self.D, "D")
        p, m = D.shape
        B = np.asarray(self.B, dtype=float).reshape(n, m)
        C = np.asarray(self.C, dtype=float).reshape(p, n)
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got {A.shape}")
        for name, val in (("A", A), ("B", B), ("C", C)):
            if not np.all(np.isfinite(val)):
                raise ValueError(f"{name} must be finite")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)

    @property
    def n_states(self) -> int:
        """Number of states, the size of A."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs, the columns of B."""
        return self.D.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs, the rows of C."""
        return self.D.shape[0]

    def poles(self) -> np.ndarray:
        """Eigenvalues of A."""
        return np.linalg.eigvals(self.A) if self.n_states else np.zeros(0, dtype=complex)

    def evaluate(self, s) -> np.ndarray:
        """G(s) = D + C (sI - A)^-1 B at complex frequencies s, (len(s), p, m)."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        n = self.n_states
        out = np.broadcast_to(self.D.astype(complex), (len(s),) + self.D.shape).copy()
        if n:
            M = s[:, None, None] * np.eye(n)[None] - self.A[None]
            X = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (len(s), n, self.n_inputs)))
            out += self.C[None] @ X
        return out

    def shifted(self, nu: float) -> "StateSpace":
        """G - nu I (square systems): D - nu I."""
        if self.n_inputs != self.n_outputs:
            raise ValueError("G - nu I needs a square system")
        return StateSpace(self.A, self.B, self.C, self.D - nu * np.eye(self.n_inputs))


@dataclass(frozen=True, eq=False)
class ModeBlock:
    """One spectral block: ``A_k`` with a cluster of poles, and its part of B and C.

    ``E`` (n, k) and ``F`` (k, n) map the block into the original state
    coordinates (``F E = I``, ``A E = E A_k``), so a change ``dA_k`` of the
    block is ``E dA_k F`` there. After :func:`minimal_realization` they map
    into the minimal realisation's block-diagonal coordinates.
    """

    A: np.ndarray  # (k, k)
    B: np.ndarray  # (k, m)
    C: np.ndarray  # (p, k)
    E: np.ndarray  # (n, k)
    F: np.ndarray  # (k, n)
    center: complex  # mean of the cluster's poles with Im >= 0 (exactly real for a real cluster)
    scale: float = 1.0  # ||A||_2 of the (balanced) system the block came from: the rounding scale
    b_scale: float = 1.0  # ||F_k|| ||B|| in balanced coordinates: the size F_k B would have, generically
    c_scale: float = 1.0  # ||C|| ||E_k|| in balanced coordinates

    @property
    def dim(self) -> int:
        """Size of the block (1 for a real pole, 2 for a pair, more for a defective cluster)."""
        return self.A.shape[0]

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of the block, 1/s."""
        return np.linalg.eigvals(self.A) if self.dim else np.zeros(0, dtype=complex)

    @property
    def is_pair(self) -> bool:
        """True for a complex-conjugate cluster (poles off the real axis)."""
        return abs(self.center.imag) > 0.0

    @property
    def frequency(self) -> float:
        """|center|, rad/s: the undamped natural frequency of a second-order mode."""
        return float(abs(self.center))

    def nilpotency(self) -> float:
        """Size of the block's nilpotent part relative to the system's scale ``||A||``.

        ``||A_k - c I|| / ||A||`` for a real cluster and ``||(A_k - c I)(A_k -
        conj(c) I)|| / (2 |c| ||A||)`` for a pair (zero for a lone pair). In a
        minimal block a first-order pole leaves only rounding here (~1e-16
        times the transformations' condition numbers); a pole of order two or
        more (a Jordan block, e.g. the 1/s^2 of a rigid position) leaves its
        coupling, e.g. 1 (1/s) against ||A|| ~ 1e9 for the rig: ~1e-9.
        """
        if self.dim == 0 or (self.is_pair and self.dim == 2):
            return 0.0
        c = self.center
        I = np.eye(self.dim)
        if self.is_pair:
            X = (self.A - c * I) @ (self.A - np.conj(c) * I)
            return float(norm2(X) / (2.0 * abs(c) * self.scale))
        return float(norm2(self.A - c.real * I) / self.scale)

    def residue(self) -> np.ndarray:
        """Residue of the block's transfer function at ``center`` (p, m), complex.

        Exact for a semisimple block whose poles all equal ``center`` (and
        its conjugate): ``C P B`` with the spectral projector ``P = I`` (real)
        or ``(A - conj(c) I) / (c - conj(c))`` (pair).
        """
        if self.dim == 0:
            return np.zeros((self.C.shape[0], self.B.shape[1]), dtype=complex)
        c = self.center
        if self.is_pair:
            P = (self.A - np.conj(c) * np.eye(self.dim)) / (c - np.conj(c))
            return self.C @ P @ self.B
        return (self.C @ self.B).astype(complex)

    def evaluate(self, s) -> np.ndarray:
        """C_k (sI - A_k)^-1 B_k at s, (len(s), p, m): :meth:`ModalRealization.evaluate` of this block alone."""
        return ModalRealization((self,), np.zeros((self.C.shape[0], self.B.shape[1]))).evaluate(s)


@dataclass(frozen=True, eq=False)
class ModalRealization:
    """A block-diagonal realisation: ``A = diag(A_k)``, ``B = col(B_k)``, ``C = [C_k]``, ``D``."""

    blocks: tuple
    D: np.ndarray
    removed: dict = field(default_factory=dict)  # diagnostics of minimal_realization

    @property
    def n_states(self) -> int:
        """Number of states over all blocks."""
        return sum(b.dim for b in self.blocks)

    def state_space(self) -> StateSpace:
        """The block-diagonal (A, B, C, D)."""
        p, m = self.D.shape
        ks = [b.dim for b in self.blocks]
        n = sum(ks)
        A = scipy.linalg.block_diag(*[b.A for b in self.blocks]) if n else np.zeros((0, 0))
        B = np.vstack([b.B for b in self.blocks]) if n else np.zeros((0, m))
        C = np.hstack([b.C for b in self.blocks]) if n else np.zeros((p, 0))
        return StateSpace(A, B, C, self.D)

    def poles(self) -> np.ndarray:
        """Eigenvalues of all blocks, 1/s."""
        return np.concatenate([b.poles for b in self.blocks]) if self.blocks else np.zeros(0, dtype=complex)

    @functools.cached_property
    def _stacks(self):
        """The blocks grouped by size for :meth:`evaluate`: per size k, (their indices, then for k = 2 the
        coefficients (P, Q, tr A_k, det A_k) of ``C_k (sI - A_k)^-1 B_k = (s P + Q) / (s^2 - tr A_k s + det A_k)``
        with ``P = C_k B_k``, ``Q = C_k (A_k - tr A_k I) B_k`` (``adj(sI - A_k) = sI + A_k - tr A_k I``), else the
        stacked A's, B's and C's)."""
        out = []
        for k in sorted({b.dim for b in self.blocks if b.dim}):
            idx = [i for i, b in enumerate(self.blocks) if b.dim == k]
            A = np.stack([self.blocks[i].A for i in idx])
            B = np.stack([self.blocks[i].B for i in idx])
            C = np.stack([self.blocks[i].C for i in idx])
            if k == 2:
                tr = A[:, 0, 0] + A[:, 1, 1]
                det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
                Q = C @ (A - tr[:, None, None] * np.eye(2)) @ B
                out.append((idx, 2, (C @ B, Q, tr, det)))
            else:
                out.append((idx, k, (A, B.astype(complex), C)))
        return out

    def evaluate(self, s) -> np.ndarray:
        """G(s) at complex s, (len(s), p, m): D plus each block's ``C_k (sI - A_k)^-1 B_k``, a 2 x 2 block by
        its closed form, the others of one size solved together."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        out = np.broadcast_to(self.D.astype(complex), (len(s),) + self.D.shape).copy()
        for idx, k, data in self._stacks:
            if k == 2:
                P, Q, tr, det = data
                inv_den = 1.0 / ((s[:, None] - tr) * s[:, None] + det)  # (len(s), nb)
                out += np.einsum("sk,kpm->spm", s[:, None] * inv_den, P) + np.einsum("sk,kpm->spm", inv_den, Q)
            else:
                A, B, C = data
                M = s[:, None, None, None] * np.eye(k) - A[None]
                X = np.linalg.solve(M, np.broadcast_to(B, (len(s),) + B.shape))
                out += (C[None] @ X).sum(axis=1)
        return out


# ---------------------------------------------------------------------------
# Spectral block decomposition
# ---------------------------------------------------------------------------


def _default_cluster_tol(A) -> float:
    """Absolute tolerance that keeps a defective eigenvalue's spread in one cluster.

    A Jordan block of order 2 perturbed by rounding splits by about
    ``sqrt(eps ||A||)``; 100 times that is still far below the gaps between
    the rig's modes (> 1 rad/s).
    """
    nA = np.linalg.norm(A, 1) if A.size else 0.0
    return 100.0 * np.sqrt(np.finfo(float).eps * max(nA, 1.0))


def _clusters(lam, atol, rtol):
    """Group eigenvalues (transitively) whose distance is <= atol + rtol max(|a|, |b|); conjugates together."""
    z = np.where(lam.imag < 0, np.conj(lam), lam)  # fold onto Im >= 0
    n = len(z)
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    order = np.argsort(np.abs(z))
    for a_i in range(n):
        i = order[a_i]
        for b_i in range(a_i + 1, n):
            j = order[b_i]
            if abs(z[j]) - abs(z[i]) > atol + rtol * abs(z[j]):
                break
            if abs(z[i] - z[j]) <= atol + rtol * max(abs(z[i]), abs(z[j])):
                parent[find(i)] = find(j)
    groups = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    out = [np.array(sorted(g)) for g in groups.values()]
    out.sort(key=lambda g: (np.mean(np.abs(z[g])), np.mean(z[g].real)))
    result = []
    for g in out:
        c = complex(np.mean(z[g]))
        if abs(c.imag) <= atol + rtol * abs(c):
            c = complex(c.real, 0.0)  # a real cluster (e.g. a split Jordan block on the real axis)
        result.append((lam[g], c))
    return result


def modal_decomposition(sys: StateSpace, *, cluster_atol: float | None = None,
                        cluster_rtol: float = 1e-6) -> ModalRealization:
    """Block-diagonalise ``sys`` by clusters of poles (see the module docstring).

    Parameters
    ----------
    sys : StateSpace
    cluster_atol, cluster_rtol : float
        Two poles belong to one cluster if ``|a - b| <= atol + rtol max(|a|, |b|)``
        (``atol`` default: :func:`_default_cluster_tol`).

    Returns
    -------
    ModalRealization
        Same transfer function, ``A`` block diagonal with one block per cluster
        (ordered by |pole|), each block basis orthonormal.
    """
    n = sys.n_states
    if n == 0:
        return ModalRealization((), sys.D)
    # Balance first (a diagonal similarity, exact in floating point: powers of 2).
    # The rig's [q, qdot] states have ||A|| ~ omega_max^2 ~ 1e9; balanced, ~ omega_max,
    # so the rounding of the transformations below is ~ eps omega_max, not eps omega_max^2.
    A, Tb = scipy.linalg.matrix_balance(sys.A, permute=False)
    tb = np.diag(Tb)
    B = sys.B / tb[:, None]
    C = sys.C * tb[None, :]
    atol = _default_cluster_tol(A) if cluster_atol is None else float(cluster_atol)
    lam = np.linalg.eigvals(A)
    clusters = _clusters(lam, atol, cluster_rtol)
    scale = max(float(norm2(A)), 1e-300)
    nB = float(norm2(B)) if B.size else 0.0
    nC = float(norm2(C)) if C.size else 0.0
    T, Z = scipy.linalg.schur(A, output="real")
    W, Winv, Trem = Z, Z.T, T
    blocks = []
    clusters = list(clusters)
    idx = 0
    while idx < len(clusters):
        members, center = clusters[idx]
        k = len(members)
        if idx == len(clusters) - 1:
            E, F, Ak = W, Winv, Trem
        else:
            # each eigenvalue of the (recomputed) Schur form goes to its nearest cluster
            rest = [np.where(m.imag < 0, np.conj(m), m) for m, _ in clusters[idx:]]
            all_f = np.concatenate(rest)
            own = np.zeros(len(all_f), dtype=bool)
            own[: len(rest[0])] = True

            def in_cluster(re, im, all_f=all_f, own=own):
                return bool(own[int(np.argmin(np.abs(all_f - complex(re, abs(im)))))])

            Ts, Zs, sdim = scipy.linalg.schur(Trem, output="real", sort=in_cluster)
            if sdim != k:
                # rounding moved a pole across to a neighbouring cluster: merge the two and retry
                c0 = rest[0]
                j = 1 + int(np.argmin([np.min(np.abs(c0[:, None] - f[None, :])) for f in rest[1:]]))
                merged = np.concatenate([members, clusters[idx + j][0]])
                fm = np.where(merged.imag < 0, np.conj(merged), merged)
                c = complex(np.mean(fm))
                if abs(c.imag) <= atol + cluster_rtol * abs(c):
                    c = complex(c.real, 0.0)
                del clusters[idx + j]
                clusters[idx] = (merged, c)
                continue
            T11, T12, T22 = Ts[:k, :k], Ts[:k, k:], Ts[k:, k:]
            X = scipy.linalg.solve_sylvester(T11, -T22, -T12)  # T11 X - X T22 = -T12
            E = W @ Zs[:, :k]
            F = (Zs[:, :k].T - X @ Zs[:, k:].T) @ Winv
            Ak = T11
            W = W @ (Zs[:, :k] @ X + Zs[:, k:])
            Winv = Zs[:, k:].T @ Winv
            Trem = T22
        # orthonormalise the block basis: E = Q R -> E' = Q, F' = R F, A' = R A R^-1
        Q, R = np.linalg.qr(E)
        Ak = np.linalg.solve(R.T, (R @ Ak).T).T
        F = R @ F
        E = Q
        # back to the caller's coordinates: x = Tb x_bal
        blocks.append(ModeBlock(A=Ak, B=F @ B, C=C @ E, E=tb[:, None] * E, F=F / tb[None, :],
                                center=complex(center), scale=scale,
                                b_scale=float(norm2(F)) * nB, c_scale=nC))
        idx += 1
    return ModalRealization(tuple(blocks), sys.D)


# ---------------------------------------------------------------------------
# Minimal realisation
# ---------------------------------------------------------------------------


def _range_basis(M, tol):
    """Orthonormal basis of the column space of M (singular values > tol)."""
    if M.size == 0:
        return np.zeros((M.shape[0], 0))
    U, s, _ = np.linalg.svd(M, full_matrices=False)
    return U[:, s > tol]


def minimal_realization(sys: StateSpace, *, rtol: float = DEFAULT_RTOL, cluster_atol: float | None = None,
                        cluster_rtol: float = 1e-6) -> ModalRealization:
    """A minimal, block-diagonal realisation of ``sys`` (see the module docstring).

    Per spectral block ``(A_k, B_k, C_k)`` (orthonormal basis ``E_k``, dual
    rows ``F_k``): the controllable subspace is the range of ``[B_k, A B_k,
    ..., A^(k-1) B_k]`` with ``A = A_k / ||A_k||`` (same subspace, powers of
    unit size), keeping singular values above ``rtol ||F_k|| ||B||``; the
    observable part of the result is the row space of its observability
    matrix above ``rtol ||C||``. States outside both are removed.

    Returns
    -------
    ModalRealization
        With ``removed`` = {"total": states removed, "blocks": [(center,
        dim before, dim after), ...] for every block that lost states}.
    """
    modal = modal_decomposition(sys, cluster_atol=cluster_atol, cluster_rtol=cluster_rtol)
    blocks = []
    report = []
    total = 0
    for blk in modal.blocks:
        k = blk.dim
        sA = max(norm2(blk.A), 1e-300)
        As = blk.A / sA
        # controllable part
        Kc = [blk.B]
        for _ in range(k - 1):
            Kc.append(As @ Kc[-1])
        tol_c = rtol * blk.b_scale
        U = _range_basis(np.hstack(Kc), tol_c)
        A1, B1, C1 = U.T @ blk.A @ U, U.T @ blk.B, blk.C @ U
        E1, F1 = blk.E @ U, U.T @ blk.F
        # observable part of the controllable part
        k1 = A1.shape[0]
        As1 = A1 / sA
        Ob = [C1]
        for _ in range(k1 - 1):
            Ob.append(Ob[-1] @ As1)
        tol_o = rtol * blk.c_scale
        V = _range_basis(np.vstack(Ob).T, tol_o) if k1 else np.zeros((0, 0))
        A2, B2, C2 = V.T @ A1 @ V, V.T @ B1, C1 @ V
        E2, F2 = E1 @ V, V.T @ F1
        k2 = A2.shape[0]
        if k2 < k:
            report.append((blk.center, k, k2))
            total += k - k2
        if k2:
            blocks.append(ModeBlock(A=A2, B=B2, C=C2, E=E2, F=F2, center=blk.center, scale=blk.scale,
                                    b_scale=blk.b_scale, c_scale=blk.c_scale))
    # E, F now map into the original coordinates; re-express them for the minimal coordinates
    offsets = np.cumsum([0] + [b.dim for b in blocks])
    n_min = int(offsets[-1])
    out = []
    for i, b in enumerate(blocks):
        E = np.zeros((n_min, b.dim))
        E[offsets[i]:offsets[i + 1]] = np.eye(b.dim)
        out.append(ModeBlock(A=b.A, B=b.B, C=b.C, E=E, F=E.T.copy(), center=b.center, scale=b.scale,
                             b_scale=b.b_scale, c_scale=b.c_scale))
    return ModalRealization(tuple(out), sys.D, {"total": total, "blocks": report, "original_states": sys.n_states})


# ---------------------------------------------------------------------------
# Modal damping
# ---------------------------------------------------------------------------


def _damped_block(blk: ModeBlock, zeta: float, rank_rtol: float = 1e-6) -> np.ndarray:
    """A_k with 2 zeta omega etadot added to the undamped second-order mode of a 2-state pair block.

    In the block's coordinates the input enters along one direction ``w``
    (``B_k = w b^T``, rank 1: a force drives the modal *velocity*), so the
    mode is ``x = eta e_a + etadot w`` with ``e_a = A_k w`` (``A w = e_a``,
    ``A e_a = -omega^2 w``). Damping subtracts ``2 zeta omega etadot`` from
    ``etaddot``: ``A_k - 2 zeta omega w f_b^T`` with ``f_b`` the etadot row
    of ``[e_a, w]^-1``. The poles move to ``-zeta omega +- j omega sqrt(1 - zeta^2)``.
    """
    if blk.dim != 2:
        raise ValueError(
            f"modal damping needs one second-order mode per block; the block at {blk.center:.6g} rad/s "
            f"has {blk.dim} states (repeated frequencies)"
        )
    U, s, _ = np.linalg.svd(blk.B)
    if s[0] == 0.0 or (len(s) > 1 and s[1] > rank_rtol * s[0]):
        raise ValueError(
            f"modal damping: the input of the mode at {abs(blk.center):.6g} rad/s does not enter as a force "
            f"(rank of its input map > 1: singular values {s.tolist()})"
        )
    w = U[:, 0]
    e_a = blk.A @ w
    Fb = np.linalg.inv(np.column_stack([e_a, w]))[1]
    omega = abs(blk.center)
    return blk.A - 2.0 * zeta * omega * np.outer(w, Fb)


def add_modal_damping(real: ModalRealization, zeta: float, *, axis_rtol: float = 1e-6,
                      full: StateSpace | None = None):
    """Add modal damping ``2 zeta omega_alpha etadot_alpha`` to every undamped flexible mode.

    A mode is a pair block whose poles lie on the imaginary axis to
    ``|Re| <= axis_rtol |pole|``; the rigid poles at s = 0 and the modes off
    the axis (e.g. the Baumgarte modes) are left alone.

    Parameters
    ----------
    real : ModalRealization
        From :func:`modal_decomposition` or :func:`minimal_realization`.
    zeta : float
        Damping ratio, >= 0.
    full : StateSpace, optional
        If given, ``real`` is its decomposition and the damped ``A`` of
        ``full`` (in ``full``'s own coordinates, ``A + sum E dA_k F``) is
        returned instead of a new ModalRealization.

    Returns
    -------
    ModalRealization, or ndarray if ``full`` is given.
    """
    if not np.isfinite(zeta) or zeta < 0:
        raise ValueError(f"zeta_s = {zeta!r} is out of range; valid: >= 0 (modal damping ratio)")
    blocks = []
    dA_full = None if full is None else np.zeros_like(full.A)
    for blk in real.blocks:
        on_axis = blk.is_pair and abs(blk.center.real) <= axis_rtol * abs(blk.center)
        if zeta > 0 and on_axis:
            Anew = _damped_block(blk, zeta)
            if dA_full is not None:
                dA_full += blk.E @ (Anew - blk.A) @ blk.F
            lam = np.linalg.eigvals(Anew)
            center = complex(np.mean(np.where(lam.imag < 0, np.conj(lam), lam)))
            blk = ModeBlock(A=Anew, B=blk.B, C=blk.C, E=blk.E, F=blk.F, center=center, scale=blk.scale,
                            b_scale=blk.b_scale, c_scale=blk.c_scale)
        blocks.append(blk)
    if full is not None:
        return full.A + dA_full
    return ModalRealization(tuple(blocks), real.D, dict(real.removed))
