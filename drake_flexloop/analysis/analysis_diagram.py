"""The analysis diagram of Section 3 and its linearisation with Drake: G(s) of eq. (29).

:func:`build_analysis_diagram` wires either plant between the load-sharing
input map (28) and the mu-tip rate (7)::

    tau_hat --> LoadSharing --tau--> plant --theta, theta_dot, q_e, q_e_dot--> MuTipRate --> rho_mu_dot
                    ^                  |
                    +------ theta -----+

and exports exactly one input, ``tau_hat`` (3), and one output,
``rho_mu_dot`` (3), the pair that Drake's ``Linearize`` accepts.
:func:`linearize_analysis` linearises it at rest at a payload pose and
reduces the result to a minimal realisation
(:func:`drake_flexloop.analysis.lti.minimal_realization`): the reduction removes

* the loop-closure stabilisation modes (Baumgarte: closure error
  ``e'' + 2 alpha e' + alpha^2 e = 0`` whatever the torques, so these
  modes are uncontrollable; a defective cluster at ``-alpha``),
* the rigid positions (the output is a rate, so they are unobservable: of
  the six poles at s = 0 three remain, the 1/s term of eq. 29),
* any other uncontrollable or unobservable direction (e.g. of the design
  plant's cut-chain joint coordinates),

block by block of a spectral decomposition, with rank thresholds relative
to the whole system (module :mod:`drake_flexloop.analysis.lti`).

Modal damping ``zeta_s``: ``2 zeta_s omega_alpha etadot_alpha`` added to
each closed-loop flexible mode of eq. (25) *in the linearised model*
(:func:`drake_flexloop.analysis.lti.add_modal_damping`); default 0, as in the paper.

:func:`compare_with_modal` checks the linearisation against eq. (29) built
from :mod:`drake_flexloop.model.modal`.
"""

from __future__ import annotations

import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Linearize

from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.analysis.lti import DEFAULT_RTOL, ModalRealization, StateSpace, add_modal_damping, minimal_realization
from drake_flexloop.model.modal import ModalAnalysis, modal_analysis
from drake_flexloop.model.rig import Rig
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.systems.analysis_systems import LoadSharing, MuTipRate
from drake_flexloop.systems.assembly import PLANTS, add_plant, tau_input

__all__ = [
    "PLANTS",
    "AnalysisDiagram",
    "LinearisedAnalysis",
    "build_analysis_diagram",
    "linearize_analysis",
    "compare_with_modal",
    "eq29_state_space",
    "check_pose",
    "check_zeta_s",
    "quiet_autodiff_pow",
]

def check_zeta_s(zeta_s) -> float:
    """``zeta_s`` as a float >= 0, else ValueError naming it."""
    if isinstance(zeta_s, bool) or not isinstance(zeta_s, (int, float, np.integer, np.floating)):
        raise ValueError(f"zeta_s = {zeta_s!r} has the wrong type; expected a number >= 0")
    z = float(zeta_s)
    if not np.isfinite(z) or z < 0.0:
        raise ValueError(f"zeta_s = {zeta_s!r} is out of range; valid: >= 0 (modal damping ratio)")
    return z


def check_pose(rig: Rig, rho) -> np.ndarray:
    """``rho`` as a (3,) float array that both arms reach; raises UnreachablePoseError otherwise."""
    rho = rig.reference_pose if rho is None else np.asarray(rho, dtype=float)
    if rho.shape != (3,) or not np.all(np.isfinite(rho)):
        raise ValueError(f"rho must be 3 finite numbers [x, y, phi] (m, m, rad), got {rho!r}")
    rigid_inverse_kinematics(rig, rho)  # raises UnreachablePoseError with the reason
    return rho


@contextmanager
def quiet_autodiff_pow():
    """Silence numpy's spurious "divide by zero encountered in power" on AutoDiffXd ``x**2`` at x = 0.

    pydrake's AutoDiffXd power returns the right value and derivative (0, 0)
    there, but numpy's object-array power emits a RuntimeWarning, which the
    test suite turns into an error. Only that one message is ignored.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="divide by zero encountered in power", category=RuntimeWarning)
        yield


@dataclass
class AnalysisDiagram:
    """The diagram tau_hat -> rho_mu_dot and a context at rest at ``rho``."""

    diagram: object
    context: object
    plant_system: object
    rig: Rig
    plant: str
    rho: np.ndarray
    mu: float
    C1: float


def build_analysis_diagram(rig: Rig, plant: str = "truth", *, mu: float, C1: float, rho=None,
                           baumgarte_rate: float | None = None, plant_damping_ratio: float = 0.0) -> AnalysisDiagram:
    """The analysis diagram (module docstring) at rest at payload pose ``rho``.

    Parameters
    ----------
    rig : Rig
    plant : {"truth", "design"}
    mu : float
        In [0, 1], eq. (7).
    C1 : float
        In (0, 1), eq. (28).
    rho : array_like (3,), optional
        Payload pose [x, y, phi] (m, m, rad); default the reference pose.
    plant_damping_ratio : float
        The plant's own modal damping (see :func:`add_plant`); default 0.

    Raises
    ------
    ValueError
        For mu, C1 or plant out of range; UnreachablePoseError for a pose
        outside the workspace.
    """
    mu = check_mu(mu)
    C1 = check_C1(C1)
    rho = check_pose(rig, rho)
    b = DiagramBuilder()
    p = add_plant(b, rig, plant, baumgarte_rate=baumgarte_rate, damping_ratio=plant_damping_ratio)
    ls = b.AddNamedSystem("load_sharing", LoadSharing(rig, C1=C1))
    mt = b.AddNamedSystem("mu_tip_rate", MuTipRate(rig, mu=mu, C1=C1))
    b.Connect(ls.GetOutputPort("tau"), tau_input(p))
    b.Connect(p.GetOutputPort("theta"), ls.GetInputPort("theta"))
    for name in ("theta", "theta_dot", "q_e", "q_e_dot"):
        b.Connect(p.GetOutputPort(name), mt.GetInputPort(name))
    b.ExportInput(ls.GetInputPort("tau_hat"), "tau_hat")
    b.ExportOutput(mt.GetOutputPort("rho_mu_dot"), "rho_mu_dot")
    d = b.Build()
    d.set_name(f"analysis_{plant}")
    ctx = d.CreateDefaultContext()
    p.set_initial_pose(ctx, rho)
    d.GetInputPort("tau_hat").FixValue(ctx, np.zeros(3))
    return AnalysisDiagram(d, ctx, p, rig, plant, rho, mu, C1)


@dataclass
class LinearisedAnalysis:
    """Drake's linearisation of the analysis diagram, reduced, with optional modal damping."""

    rig: Rig
    plant: str
    rho: np.ndarray
    mu: float
    C1: float
    zeta_s: float
    full: StateSpace  # Drake's Linearize, all states of the diagram
    minimal: ModalRealization  # minimal, undamped
    model: ModalRealization  # minimal, with zeta_s
    timing: dict  # s: "build", "linearize", "minimal_realization"

    @property
    def state_space(self) -> StateSpace:
        """The analysed (A, B, C, D): minimal, with zeta_s."""
        return self.model.state_space()


def linearize_analysis(rig: Rig, plant: str = "truth", *, mu: float, C1: float, rho=None, zeta_s: float = 0.0,
                       rtol: float = DEFAULT_RTOL, baumgarte_rate: float | None = None) -> LinearisedAnalysis:
    """Linearise the analysis diagram at rest with Drake and reduce it (module docstring).

    Parameters
    ----------
    rig, plant, mu, C1, rho
        As :func:`build_analysis_diagram`.
    zeta_s : float
        Modal damping ratio added to each flexible mode of the linearised
        model, >= 0 (default 0, the paper's).
    rtol : float
        Relative rank threshold of the minimal realisation.

    Returns
    -------
    LinearisedAnalysis
    """
    zeta_s = check_zeta_s(zeta_s)
    t0 = time.perf_counter()
    ad = build_analysis_diagram(rig, plant, mu=mu, C1=C1, rho=rho, baumgarte_rate=baumgarte_rate)
    t1 = time.perf_counter()
    d = ad.diagram
    with quiet_autodiff_pow():
        lin = Linearize(
            d, ad.context,
            input_port_index=d.GetInputPort("tau_hat").get_index(),
            output_port_index=d.GetOutputPort("rho_mu_dot").get_index(),
            equilibrium_check_tolerance=1e-8,
        )
    t2 = time.perf_counter()
    full = StateSpace(lin.A(), lin.B(), lin.C(), lin.D())
    minimal = minimal_realization(full, rtol=rtol)
    model = add_modal_damping(minimal, zeta_s) if zeta_s > 0 else minimal
    t3 = time.perf_counter()
    return LinearisedAnalysis(
        rig=rig, plant=plant, rho=ad.rho, mu=ad.mu, C1=ad.C1, zeta_s=zeta_s, full=full, minimal=minimal,
        model=model, timing={"build": t1 - t0, "linearize": t2 - t1, "minimal_realization": t3 - t2},
    )


def eq29_state_space(ma: ModalAnalysis, *, C1: float, mu: float) -> StateSpace:
    """A realisation of G(s) of eq. (29) from the modal analysis (no Drake): the modal route.

    States ``[etadot_r (3), (eta_alpha, etadot_alpha) per mode]``: the rigid
    part ``xdot = tau_hat``, ``y = J_1theta M_zz,rr^-1 J_1theta^T x`` (the 1/s
    term) and per mode ``etaddot = -omega^2 eta + b^T tau_hat``, ``y = c
    etadot`` (``s / (s^2 + omega^2) c b^T``).
    """
    C1, mu = check_C1(C1), check_mu(mu)
    b, c = ma.b_modes(C1=C1), ma.c_modes(C1=C1, mu=mu)
    n_m = len(ma.omega)
    n = 3 + 2 * n_m
    A = np.zeros((n, n))
    B = np.zeros((n, 3))
    C = np.zeros((3, n))
    B[:3] = np.eye(3)
    C[:, :3] = ma.rigid_residue
    for a, w in enumerate(ma.omega):
        i = 3 + 2 * a
        A[i, i + 1] = 1.0
        A[i + 1, i] = -w**2
        B[i + 1] = b[:, a]
        C[:, i + 1] = c[:, a]
    return StateSpace(A, B, C, np.zeros((3, 3)))


def _split_blocks(real: ModalRealization, axis_rtol: float = 1e-6):
    """(rigid blocks at s = 0, flexible pair blocks sorted by frequency, other blocks)."""
    scale = max([abs(b.center) for b in real.blocks] + [1.0])
    rigid, flex, other = [], [], []
    for b in real.blocks:
        if not b.is_pair and abs(b.center) <= 1e-6 * scale:
            rigid.append(b)
        elif b.is_pair and abs(b.center.real) <= axis_rtol * abs(b.center):
            flex.append(b)
        else:
            other.append(b)
    flex.sort(key=lambda b: b.frequency)
    return rigid, flex, other


def compare_with_modal(lin: LinearisedAnalysis, ma: ModalAnalysis | None = None) -> dict:
    """Poles and residues of the (undamped, minimal) linearisation against eq. (29).

    Truth plant: the flexible poles ``+- j omega_alpha`` against eq. (22),
    each residue at ``j omega_alpha`` against ``c_alpha b_alpha^T / 2``
    (eqs. 27, 30; ``s / (s^2 + omega^2) = (1/2) / (s - j omega) + (1/2) /
    (s + j omega)``), and the residue at s = 0 against ``J_1theta M_zz,rr^-1
    J_1theta^T``.

    Design plant: its modes are those of ``(K_ee, Mhat_ee)`` (eq. 46 with
    ``Mhat_ee`` at the reference pose), and Lemma 1's proof gives the
    residues ``(1 - mu) bhat bhat^T / 2`` with ``bhat_alpha = -(C1 J_1e
    q_1e,alpha + C2 J_2e q_2e,alpha)``: they are compared with that form.

    Returns
    -------
    dict
        ``pole_max_rel_err``, ``residue_max_err_rel`` (max entry error over
        the largest residue entry), ``rigid_residue_max_err_rel``,
        ``max_rel_err`` (the largest of the three), ``n_modes_linearized``,
        ``n_modes_modal``, ``residue_max_asymmetry_rel`` (of the linearised
        flexible residues), per-mode ``frequencies_hz`` (pairs).
    """
    ma = modal_analysis(lin.rig, lin.rho) if ma is None else ma
    rigid, flex, other = _split_blocks(lin.minimal)
    omega_lin = np.array([b.frequency for b in flex])
    res_lin = [b.residue() for b in flex]
    mu, C1 = lin.mu, lin.C1
    if lin.plant == "truth":
        omega_ref = ma.omega
        c, bb = ma.c_modes(C1=C1, mu=mu), ma.b_modes(C1=C1)
        res_ref = [0.5 * np.outer(c[:, a], bb[:, a]) for a in range(len(omega_ref))]
    else:
        if not np.allclose(lin.rho, lin.rig.reference_pose):
            ma_ref = modal_analysis(lin.rig, lin.rig.reference_pose)
        else:
            ma_ref = ma
        omega_ref = ma_ref.omega
        Phi = ma_ref.z_modes[3:]  # elastic parts, Mhat_ee-normalised
        N2 = 2 * lin.rig.N
        bhat = -(C1 * ma.J_1e @ Phi[:N2] + (1 - C1) * ma.J_2e @ Phi[N2:])
        res_ref = [0.5 * (1 - mu) * np.outer(bhat[:, a], bhat[:, a]) for a in range(len(omega_ref))]
    # pair each linearised mode with the nearest modal frequency
    pole_err, res_err = [], []
    largest = max([np.max(np.abs(r)) for r in res_ref] + [1e-300])
    used = set()
    pairs = []
    for i, w in enumerate(omega_lin):
        j = int(np.argmin(np.abs(omega_ref - w)))
        used.add(j)
        pairs.append((float(w / (2 * np.pi)), float(omega_ref[j] / (2 * np.pi))))
        pole_err.append(abs(w - omega_ref[j]) / omega_ref[j])
        res_err.append(np.max(np.abs(res_lin[i] - res_ref[j])) / largest)
    # modes of eq. (29) missing from the minimal realisation carry residues below the threshold
    missing = [j for j in range(len(omega_ref)) if j not in used]
    missing_res = max([np.max(np.abs(res_ref[j])) / largest for j in missing] + [0.0])
    R0_lin = sum((b.residue() for b in rigid), np.zeros((3, 3), dtype=complex))
    R0_ref = ma.rigid_residue
    rigid_err = float(np.max(np.abs(R0_lin - R0_ref)) / np.max(np.abs(R0_ref)))
    asym = [np.max(np.abs(r - r.conj().T)) for r in res_lin]
    out = {
        "plant": lin.plant,
        "n_modes_linearized": len(flex),
        "n_modes_modal": len(omega_ref),
        "n_rigid_states": sum(b.dim for b in rigid),
        "n_other_states": sum(b.dim for b in other),
        "pole_max_rel_err": float(max(pole_err, default=0.0)),
        "residue_max_err_rel": float(max(res_err, default=0.0)),
        "missing_modes_max_residue_rel": float(missing_res),
        "rigid_residue_max_err_rel": rigid_err,
        "residue_max_asymmetry_rel": float(max(asym, default=0.0) / largest),
        "frequencies_hz": pairs,
    }
    out["max_rel_err"] = max(out["pole_max_rel_err"], out["residue_max_err_rel"], rigid_err)
    return out
