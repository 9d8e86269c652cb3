"""(b) The KYP LMI test of positive realness, with its answer checked against the LMI.

The positive-real lemma as an LMI, solved with Drake's
``MathematicalProgram`` and an SDP solver of the wheel (Clarabel by
default; SCS and CSDP are accepted). Non-strict, so that the lossless
case is feasible::

    P = P^T >= 0,  [A^T P + P A, P B - C^T; B^T P - C, -(D + D^T) + 2 nu I] <= 0,

maximising nu (the largest nu with G - nu I positive real: the passivity index of
:mod:`drake_flexloop.analysis.positive_real`).
The answer is checked afterwards against the LMI, never trusted from a
status flag: a returned P by the largest eigenvalue of the LMI matrix
(tolerance ``LMI_RTOL`` of the size of its terms); an "infeasible" by a Farkas certificate
``Z = Re(v v^H) >= 0``, ``v = [(jw - A)^-1 B u; u]``, which gives
``<Z, LMI(P, nu)> = 2 nu |u|^2 - u^H (G + G^H)(jw) u > 0`` for *every* P
(verified on the state-space data).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClarabelSolver, CsdpSolver, MathematicalProgram, ScsSolver, SolverOptions

from drake_flexloop.analysis.frequency_test import frequency_sweep
from drake_flexloop.analysis.hermitian_part import (
    HERMITIAN_RTOL,
    _hermitian_min,
    _split,
    _square,
    _sub,
    as_modal,
    gain_scale,
)
from drake_flexloop.analysis.lti import ModalRealization, ModeBlock, norm2

__all__ = ["LMI_RTOL", "KYP_MAX_FULL_STATES", "SOLVERS", "KypResult", "kyp_test"]

LMI_RTOL = 1e-7
#: States of the off-axis part above which the full-P KYP LMI is skipped: the
#: wheel's SDP solvers scale like n^6 here (measured: 35 states 7 s with Clarabel).
KYP_MAX_FULL_STATES = 40
SOLVERS = {"clarabel": ClarabelSolver, "scs": ScsSolver, "csdp": CsdpSolver}


@dataclass
class KypResult:
    """Verdict and evidence of the KYP LMI test."""

    positive_real: bool | None  # None: not decided (skipped, or the solver's answer did not check)
    status: str  # "feasible", "infeasible", "skipped", "unverified"
    solver: str
    nu_max: float | None  # the largest nu found feasible (a verified lower bound of the passivity index)
    lmi_max_eig: float | None  # largest eigenvalue of the LMI matrix at the returned (P, nu)
    lmi_tolerance: float | None
    P_min_eig: float | None  # smallest eigenvalue of the returned P (> 0 for a minimal system)
    certificate: dict | None  # Farkas certificate of infeasibility at nu_test, verified
    parametrisation: str  # "commutant (lossless)" or "full" (+ the off-axis part)
    n_variables: int
    solve_time_s: float
    nu_test: float  # the verdict is "feasible at nu = nu_test" (0 for positive realness)
    note: str = ""
    P: np.ndarray | None = None

    def as_dict(self) -> dict:
        """The KYP LMI's result as a JSON-ready dict."""
        return {
            "positive_real": self.positive_real,
            "status": self.status,
            "solver": self.solver,
            "nu_max": self.nu_max,
            "lmi_max_eig": self.lmi_max_eig,
            "lmi_tolerance": self.lmi_tolerance,
            "P_min_eig": self.P_min_eig,
            "certificate": self.certificate,
            "parametrisation": self.parametrisation,
            "n_variables": self.n_variables,
            "solve_time_s": self.solve_time_s,
            "nu_test": self.nu_test,
            "note": self.note,
        }


def _solver_options(solver: str):
    """Tighter stopping tolerances for Clarabel.

    The largest nu often sits where the lossless part pins it (nu = 0 for a
    strictly proper positive-real G): on the central path nu trails the
    barrier parameter, and Clarabel's default absolute gap 1e-8 stops it
    at nu ~ -1e-6 (measured on the 83-state truth plant at mu = 0); at 1e-12
    it converges in two more iterations.
    """
    opts = SolverOptions()
    if solver == "clarabel":
        for key in ("tol_gap_abs", "tol_gap_rel"):
            opts.SetOption(ClarabelSolver.id(), key, 1e-12)
        opts.SetOption(ClarabelSolver.id(), "tol_feas", 1e-10)
    return opts


def _sym_basis(k: int):
    """Basis S_i of k x k symmetric matrices (E_aa; E_ab + E_ba)."""
    out = []
    for a in range(k):
        for b in range(a, k):
            S = np.zeros((k, k))
            S[a, b] = S[b, a] = 1.0
            out.append(S)
    return out


def _commutant_basis(blk: ModeBlock):
    """Basis of {S = S^T : A^T S + S A = 0} for a lossless block (null space of the Lyapunov map)."""
    k = blk.dim
    basis = _sym_basis(k)
    L = np.column_stack([(blk.A.T @ S + S @ blk.A).ravel() for S in basis])
    _, s, Vt = np.linalg.svd(L)  # L is (k^2, k(k+1)/2): len(s) = k(k+1)/2
    null = Vt[s <= 1e-8 * blk.scale]
    out = []
    for v in null:
        S = sum(c * Si for c, Si in zip(v, basis))
        if np.trace(S) < 0:
            S = -S
        out.append(S)
    return out


def _lmi_matrix(A, B, C, D, P, nu):
    m = B.shape[1]
    return np.block([[A.T @ P + P @ A, P @ B - C.T], [B.T @ P - C, -(D + D.T) + 2.0 * nu * np.eye(m)]])


def _farkas_certificate(real: ModalRealization, nu_test: float, w: float, u: np.ndarray) -> dict:
    """Check ``Z = Re(v v^H)``, ``v = [(jw - A)^-1 B u; u]`` against the LMI at nu_test (state space)."""
    ss = real.state_space()
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    n = A.shape[0]
    x = np.linalg.solve(1j * w * np.eye(n) - A, B @ u)
    v = np.concatenate([x, u])
    Z = np.real(np.outer(v, v.conj()))
    Z11, Z12 = Z[:n, :n], Z[:n, n:]
    adj = A @ Z11 + Z11 @ A.T + B @ Z12.T + Z12 @ B.T  # <Z, LMI(P)> = <adj, P> + <Z, L0>
    L0 = _lmi_matrix(A, B, C, D, np.zeros((n, n)), nu_test)
    inner0 = float(np.sum(Z * L0))
    scale = max(norm2(A) * norm2(Z11), norm2(B) * norm2(Z12), 1e-300)
    adj_rel = float(norm2(adj) / scale)
    # <Z, L0> = 2 nu |u|^2 - u^H (G + G^H) u; its rounding is ~ eps (||C|| ||x|| ||u|| + ||D|| |u|^2)
    nu_ = np.linalg.norm(u)
    inner_scale = (2 * norm2(C) * np.linalg.norm(x) * nu_
                   + (norm2(D + D.T) + 2 * abs(nu_test)) * nu_**2)
    valid = inner0 > 1e-8 * inner_scale and adj_rel <= 1e-8
    return {"frequency_hz": float(w / (2 * np.pi)), "inner_product": inner0,
            "inner_product_rel": float(inner0 / max(inner_scale, 1e-300)), "adjoint_rel": adj_rel, "valid": bool(valid)}


def kyp_test(sys, *, solver: str = "clarabel", nu_test: float = 0.0, lmi_rtol: float = LMI_RTOL,
             max_full_states: int = KYP_MAX_FULL_STATES, witness=None,
             hermitian_rtol: float = HERMITIAN_RTOL) -> KypResult:
    """(b) The KYP LMI (module docstring): maximise nu, then check the answer against the LMI.

    Structure, without loss of generality. Order the minimal realisation's
    states as (axis part, off-axis part) and take P block diagonal: the axis
    part's Hermitian part vanishes on the axis, so G - nu I is positive
    real iff the axis residues are Hermitian PSD and the off-axis part
    minus nu I is positive real, and then the block-diagonal P of the two
    parts' certificates is one. On the axis part every feasible P satisfies
    ``A^T P + P A = 0`` (``x^T P x`` cannot decrease along the lossless,
    recurrent trajectories without being constant), so P ranges over that
    commutant (one number per mode, a symmetric 3 x 3 for the rigid modes).
    A zero diagonal block of a negative-semidefinite matrix forces its
    off-diagonal blocks to zero, so the axis rows of the LMI are exactly the
    linear equalities ``P_ax B_ax = C_ax^T`` with ``P_ax >= 0``: imposed as
    such, they leave the SDP an interior (the lossless LMI itself has none,
    which stalls interior-point solvers short of nu = 0). What remains is
    the LMI of the off-axis part, with a full symmetric P (skipped above
    ``max_full_states`` states: the solvers of the wheel scale like n^6
    here), and ``-(D + D^T) + 2 nu I <= 0`` when G is lossless.

    Parameters
    ----------
    sys : StateSpace or ModalRealization
    solver : {"clarabel", "scs", "csdp"}
    nu_test : float
        The verdict is feasibility at nu = nu_test: 0 asks "is G positive real".
    lmi_rtol : float
        A returned (P, nu) passes if the assembled LMI's largest eigenvalue
        is at most ``lmi_rtol`` times the largest norm of its terms; it is
        feasible at ``nu_test`` if also ``nu >= nu_test - lmi_rtol g`` with
        ``g`` the gain scale of G.
    witness : (w, u), optional
        Frequency (rad/s) and vector (None: the eigenvector of the smallest
        eigenvalue of G + G^H there) for the Farkas certificate; default the
        minimiser of the sweep (c).
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver = {solver!r} is not a valid choice; valid: {', '.join(SOLVERS)}")
    real = as_modal(sys)
    _square(real)
    axis, stable, rhp = _split(real)
    m = real.D.shape[0]
    t0 = time.perf_counter()
    param = ("commutant equalities (axis part)" if axis else "") + (" + full P (off-axis part)" if stable else "")
    param = param.strip(" +") or "none (static)"
    if rhp:
        return KypResult(False, "infeasible", solver, None, None, None, None, None, param, 0, 0.0, nu_test,
                         note="a pole in Re s > 0: no P >= 0 has A^T P + P A <= 0 on its mode")
    n_off = sum(b.dim for b in stable)
    if n_off > max_full_states:
        return KypResult(None, "skipped", solver, None, None, None, None, None, param, 0, 0.0, nu_test,
                         note=f"off-axis part has {n_off} states > max_full_states = {max_full_states}: a full-P SDP of "
                              f"{n_off * (n_off + 1) // 2} variables is beyond the wheel's solvers in reasonable time")
    ordered = _sub(real, list(axis) + list(stable))
    ss = ordered.state_space()
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    n = A.shape[0]
    n_ax = n - n_off
    g = gain_scale(real)
    prog = MathematicalProgram()
    nu = prog.NewContinuousVariables(1, "nu")
    # --- axis part: P_ax = sum x_i S_i over each block's commutant
    ax_basis = []  # (offset, dim, [S_i])
    off = 0
    for b in axis:
        ax_basis.append((off, b.dim, _commutant_basis(b)))
        off += b.dim
    n_x = sum(len(Sb) for _, _, Sb in ax_basis)
    x = prog.NewContinuousVariables(n_x, "p_axis") if n_x else np.zeros(0, dtype=object)
    if n_ax:
        # P_ax B_ax = C_ax^T, block by block. The equations carry the rounding of
        # the residues (~1e-10 of the largest): for a block whose residue is Hermitian
        # to hermitian_rtol of the largest residue (the residue test's criterion) the
        # least-squares residual is projected out (exactly inconsistent equalities
        # would stall the solver); the check of the assembled P against the full LMI
        # below sees the true C.
        rscale = max([norm2(b.residue()) for b in real.blocks] + [1e-300])
        k = 0
        for (o, d, Sb), blk in zip(ax_basis, axis):
            Bk, Ck = B[o:o + d], C[:, o:o + d]
            if not Sb:  # P_ax = 0 on this block: feasible only if C_k = 0
                if np.any(Ck):
                    return KypResult(False, "infeasible", solver, None, None, None, None, None, param, 0,
                                     time.perf_counter() - t0, nu_test,
                                     note="an axis block admits only P = 0, but its output map is not zero")
                continue
            Aeq = np.column_stack([(Si @ Bk).ravel() for Si in Sb])
            rhs = Ck.T.ravel()
            x_ls = np.linalg.lstsq(Aeq, rhs, rcond=None)[0]
            Rk = blk.residue()
            if norm2(Rk - Rk.conj().T) <= hermitian_rtol * rscale:
                rhs = Aeq @ x_ls
            prog.AddLinearEqualityConstraint(Aeq, rhs, x[k:k + len(Sb)])
            prog.AddLinearMatrixInequalityConstraint([np.zeros((d, d))] + Sb, x[k:k + len(Sb)])
            k += len(Sb)
    # --- off-axis part: full P, LMI of size n_off + m
    Ao, Bo, Co = A[n_ax:, n_ax:], B[n_ax:], C[:, n_ax:]
    y = prog.NewContinuousVariables(n_off * (n_off + 1) // 2, "p_off") if n_off else np.zeros(0, dtype=object)
    off_basis = _sym_basis(n_off)
    L0 = -_lmi_matrix(Ao, Bo, Co, D, np.zeros((n_off, n_off)), 0.0)
    Ls = [-(_lmi_matrix(Ao, Bo, Co, D, S, 0.0) + L0) for S in off_basis]
    Lnu = np.zeros((n_off + m, n_off + m))
    Lnu[n_off:, n_off:] = -2.0 * np.eye(m)
    prog.AddLinearMatrixInequalityConstraint([L0] + Ls + [Lnu], np.concatenate([y, nu]))
    prog.AddLinearCost(-nu[0])
    result = SOLVERS[solver]().Solve(prog, None, _solver_options(solver))
    t_solve = time.perf_counter() - t0
    status = result.get_solution_result().name
    n_var = n_x + len(y) + 1
    if not result.is_success():
        cert = _certify(real, nu_test, witness)
        if cert is not None and cert["valid"]:
            return KypResult(False, "infeasible", solver, None, None, None, None, cert, param, n_var, t_solve,
                             nu_test, note=f"solver status {status}; infeasibility certified")
        return KypResult(None, "unverified", solver, None, None, None, None, cert, param, n_var, t_solve, nu_test,
                         note=f"solver status {status} and no valid infeasibility certificate")
    xs = result.GetSolution(x) if n_x else np.zeros(0)
    ys = result.GetSolution(y) if n_off else np.zeros(0)
    nus = float(result.GetSolution(nu)[0])
    P = np.zeros((n, n))
    k = 0
    for o, d, Sb in ax_basis:
        for Si in Sb:
            P[o:o + d, o:o + d] += xs[k] * Si
            k += 1
    for c, Si in zip(ys, off_basis):
        P[n_ax:, n_ax:] += c * Si
    # check against the full LMI (not the reduced one that was solved)
    M = _lmi_matrix(A, B, C, D, P, nus)
    lmax = float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
    terms = max(2 * norm2(A.T @ P), norm2(P @ B) + norm2(C),
                norm2(D + D.T), 2 * abs(nus), 1e-300)
    tol = lmi_rtol * terms
    pmin = float(np.linalg.eigvalsh(P)[0]) if n else 0.0
    ptol = lmi_rtol * max(norm2(P), 1e-300)
    if not (lmax <= tol and pmin >= -ptol):
        return KypResult(None, "unverified", solver, nus, lmax, tol, pmin, None, param, n_var, t_solve, nu_test,
                         note=f"solver status {status}: the returned P does not satisfy the LMI", P=P)
    feasible_at_test = nus >= nu_test - lmi_rtol * g
    cert = None if feasible_at_test else _certify(real, nu_test, witness)
    if not feasible_at_test and not (cert and cert["valid"]):
        return KypResult(None, "unverified", solver, nus, lmax, tol, pmin, cert, param, n_var, t_solve, nu_test,
                         note=f"solver status {status}: nu_max < nu_test but no valid certificate at nu_test", P=P)
    return KypResult(bool(feasible_at_test), "feasible", solver, nus, lmax, tol, pmin, cert, param, n_var, t_solve,
                     nu_test, note=f"solver status {status}", P=P)


def _certify(real: ModalRealization, nu_test: float, witness):
    if witness is None:
        sw = frequency_sweep(real)
        w = 2 * np.pi * sw.min_frequency_hz
    else:
        w = float(witness[0])
    _, vec, _ = _hermitian_min(real, [w], nu_test)
    u = vec[0] if witness is None or len(witness) < 2 or witness[1] is None else np.asarray(witness[1], dtype=complex)
    return _farkas_certificate(real, nu_test, w, u)
