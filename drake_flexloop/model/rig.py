"""The rig compiled for computation: geometry, mass data and shape functions.

:class:`Rig` turns the validated parameters of ``models/testbed.yaml``
(:mod:`drake_flexloop.model.params`) and an assumed-mode basis
(:mod:`drake_flexloop.model.bases`) into the flat arrays that
:mod:`drake_flexloop.model.kinematics`, :mod:`drake_flexloop.model.dynamics` and
:mod:`drake_flexloop.model.modal` use. Nothing here depends on Drake systems.

Conventions (docs/model.md sections 1-4)
-----------------------------------
Bodies are indexed ``b = 0..4`` for B1, B2, B3 (payload), B4, B5. Joint
``b + 1`` is the inboard joint of body ``b``; joint 6 joins B5 to the
ground. Each body frame has its origin at the inboard joint and its x axis
along the body axis, at the absolute angle ``beta_b``.

A flexible body is a rigid rotor on ``x in [0, l_r]``, a uniform
Euler-Bernoulli link on ``x in [l_r, l_r + l_L]`` with transverse deflection
``v(xi) = psi(xi) . q_b`` (``xi = x - l_r``, clamped at ``xi = 0``), and a
rigid stator clamped to the link tip: its frame (the *tip frame*) sits at
``(l_r + l_L, v(l_L))`` rotated by ``v'(l_L)``. The outboard joint is on the
tip-frame axis at distance ``l_s``. The payload is rigid: a "rotor" of the
payload's mass and length with no link and no stator.

Generalised coordinates ``q = col{theta_1..theta_6, q_e}`` with
``q_e = col{q_e1, q_e2, q_e4, q_e5}`` (``N`` modes per link, link order
B1, B2, B4, B5), so ``q_1e = q_e[:2N]`` and ``q_2e = q_e[2N:]`` as in
eqs. (4)-(5). Internally a *padded* layout with a (always zero) slot for the
payload, ``6 + 5N`` entries, keeps the arrays rectangular.

The link mass is represented exactly, for any basis, by ``N + 2`` *virtual
mass points*: the velocity of a link point is linear in
``phi(xi) = (1, xi, psi_1(xi) .. psi_N(xi))``, so every mass integral that
the kinetic energy needs is a contraction with the Gram matrix
``W = int rho phi phi^T dxi``; its eigen-decomposition ``W = V diag(w) V^T``
gives points ``u_c = V[:, c]`` of mass ``w_c`` with the same integrals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_flexloop.model.bases import make_basis
from drake_flexloop.model.params import RigParams, effective_b5_stator
from drake_flexloop.model.rig_loading import load_rig
from drake_flexloop.model.shape_basis import ShapeBasis, TipBody

__all__ = ["Rig", "build_rig", "BODY_NAMES", "FLEX_BODIES", "LINK_NAMES", "ILL_CONDITIONED",
           "MAX_MODES_PER_LINK"]

#: Names of the five moving bodies, in array order.
BODY_NAMES = ("B1", "B2", "B3", "B4", "B5")
#: Array indices of the flexible bodies (links 1, 2, 4, 5).
FLEX_BODIES = (0, 1, 3, 4)
#: Names of the four flexible links, in q_e order.
LINK_NAMES = ("B1", "B2", "B4", "B5")
PAYLOAD = 2
#: Largest condition number of a link's Gram matrix int rho phi phi^T accepted: rounding in the
#: mass data is amplified by up to this factor (eps * 1e12 ~ 2e-4 relative), and the monomial
#: basis loses positive definiteness of the reduced mass matrix just above it (N = 8, 1.4e13).
ILL_CONDITIONED = 1e12
#: Most shape functions per link accepted: the convergence studies go to 40; beyond 200 the
#: bases' evaluation costs minutes per link and their accuracy is not verified.
MAX_MODES_PER_LINK = 200


@dataclass(frozen=True, eq=False, repr=False)
class Rig:
    """The rig's geometry, mass data and shape functions as flat arrays.

    Build it with :func:`build_rig`. All lengths in m, masses in kg, first
    moments in kg m, inertias in kg m^2, EI in N m^2.
    """

    params: RigParams
    basis_name: str
    N: int  # shape functions per link
    bases: tuple  # ShapeBasis of links B1, B2, B4, B5
    # --- geometry per body (5,) ---
    rotor_length: np.ndarray  # l_r: body x of the link root, m
    tip_x: np.ndarray  # l_r + l_L: body x of the tip frame, m
    stator_length: np.ndarray  # l_s: tip frame to outboard joint, m
    body_length: np.ndarray  # joint-to-joint length of the rigid body, m
    # --- mass data per body (5,) ---
    rotor_mass: np.ndarray
    rotor_com: np.ndarray  # rotor mass centre, body x, m
    rotor_inertia_cm: np.ndarray  # centroidal, kg m^2
    stator_mass: np.ndarray
    stator_com: np.ndarray  # stator mass centre, tip-frame x, m
    stator_inertia_cm: np.ndarray
    # --- links: virtual mass points (5, P) and tip shape values (5, N) ---
    link_u0: np.ndarray  # coefficient of the body origin (phi_0 = 1)
    link_ux: np.ndarray  # body-x coordinate (l_r * u0 + u_xi)
    link_upsi: np.ndarray  # (5, P, N) shape-function values
    link_w: np.ndarray  # (5, P) masses, kg
    psi_tip: np.ndarray  # (5, N) psi(l_L); zero row for the payload
    dpsi_tip: np.ndarray  # (5, N) psi'(l_L), 1/m
    K_ee: np.ndarray  # (4N, 4N) stiffness, block diagonal
    motor_inertia: np.ndarray  # (6,) reflected rotor inertias on relative joint rates
    # --- joint positions of the ground ---
    joint1_position: np.ndarray  # (2,)
    joint6_position: np.ndarray  # (2,)
    # --- payload ---
    payload_com: float  # x_P: joint 3 to mass centre, m
    payload_length: float  # L_P: joint 3 to joint 4, m
    elbow_outward: tuple  # (arm 1, arm 2) True if "outward"
    # --- linear angle maps in padded coordinates ---
    A: np.ndarray  # (5, n_pad): beta_b = A[b] @ q_pad (forward chain from ground at joint 1)
    A_tip: np.ndarray  # (5, n_pad): absolute angle of each tip frame (stator)
    A_back: np.ndarray  # (5, n_pad): beta_b of B3, B4, B5 reached backwards from joint 6 (rows 2-4)
    keep: np.ndarray  # padded index of each true coordinate, (n,)
    E: np.ndarray  # (5, N, n_pad): E[b] maps q_b into the padded vector

    def __repr__(self) -> str:
        return f"Rig(basis={self.basis_name!r}, modes_per_link={self.N})"

    @property
    def n(self) -> int:
        """Number of generalised coordinates of the cut chain, 6 + 4N."""
        return 6 + 4 * self.N

    @property
    def n_pad(self) -> int:
        """Length of the padded coordinate vector, 6 + 5N."""
        return 6 + 5 * self.N

    @property
    def n_e(self) -> int:
        """Number of elastic coordinates N_e = 4N."""
        return 4 * self.N

    @property
    def reference_pose(self) -> np.ndarray:
        """The reference payload pose rho = [x, y, phi] of Table 3 (m, m, rad)."""
        return np.asarray(self.params.reference_pose, dtype=float)

    def pad(self, q):
        """Embed q (n,) into the padded layout (6 + 5N,), keeping its dtype."""
        q = np.asarray(q)
        out = np.zeros(self.n_pad, dtype=q.dtype)
        out[self.keep] = q
        return out

    def tip_deflections(self, q_e):
        """Tip deflections v(l) of the flexible links B1, B2, B4, B5, (..., 4) in m, from the elastic coordinates
        q_e (..., 4N) (eq. 5's q_1e, q_2e: links 1, 2, 4, 5 in turn)."""
        q_e = np.asarray(q_e, dtype=float)
        if self.N == 0:
            return np.zeros(q_e.shape[:-1] + (4,))
        links = q_e.reshape(q_e.shape[:-1] + (4, self.N))
        return np.einsum("...ln,ln->...l", links, self.psi_tip[list(FLEX_BODIES)])

    def slices(self) -> dict:
        """Index slices of theta_1, theta_2, q_1e and q_2e within q (eqs. 4-5)."""
        N = self.N
        return {
            "theta1": slice(0, 3),
            "theta2": slice(3, 6),
            "q1e": slice(6, 6 + 2 * N),
            "q2e": slice(6 + 2 * N, 6 + 4 * N),
        }


def _virtual_link_points(basis: ShapeBasis, rho: float, l_r: float, P: int):
    """Virtual mass points of one link: (u0, ux, upsi, w), exact for any basis."""
    mi = basis.modal_integrals(rho, 1.0)
    W = np.asarray(mi.gram, dtype=float)
    lam, V = np.linalg.eigh(W)
    k = W.shape[0]
    u0 = np.zeros(P)
    ux = np.zeros(P)
    upsi = np.zeros((P, basis.n))
    w = np.zeros(P)
    u0[:k] = V[0]
    ux[:k] = l_r * V[0] + V[1]
    upsi[:k] = V[2:].T
    w[:k] = lam
    return u0, ux, upsi, w


def build_rig(
    params: RigParams | None = None,
    *,
    modes_per_link: int | None = None,
    basis: str | None = None,
    check_conditioning: bool = True,
) -> Rig:
    """Compile the parameters into a :class:`Rig`.

    Parameters
    ----------
    params : RigParams, optional
        Validated parameters; default: ``models/testbed.yaml``.
    modes_per_link : int, optional
        N, shape functions per link (default ``flexibility.modes_per_link``).
    basis : str, optional
        Assumed-mode basis name (default ``flexibility.basis``).
    check_conditioning : bool
        Refuse (ValueError) a basis whose Gram matrix has a condition number
        above :data:`ILL_CONDITIONED` (the convergence study turns this off
        to report such counts itself).

    Raises
    ------
    ValueError
        For N outside [0, MAX_MODES_PER_LINK], an unknown basis, or an
        ill-conditioned one (the message names the basis, N and what to use).
    """
    if params is None:
        params = load_rig()
    N = params.flexibility.modes_per_link if modes_per_link is None else modes_per_link
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 0:
        raise ValueError(f"modes_per_link must be an integer >= 0, got {N!r}")
    N = int(N)
    if N > MAX_MODES_PER_LINK:
        raise ValueError(
            f"modes_per_link = {N} is out of range; valid: 0 to {MAX_MODES_PER_LINK} "
            "(beyond that the bases cost minutes per link and their accuracy is not verified)"
        )
    basis_name = params.flexibility.basis if basis is None else basis

    B = params.bodies
    stator5 = effective_b5_stator(params)
    flex = {0: (B.B1.rotor, B.B1.link, B.B1.stator),
            1: (B.B2.rotor, B.B2.link, B.B2.stator),
            3: (B.B4.rotor, B.B4.link, B.B4.stator),
            4: (B.B5.rotor, B.B5.link, stator5)}
    pay = params.payload

    rotor_length = np.zeros(5)
    tip_x = np.zeros(5)
    stator_length = np.zeros(5)
    rotor_mass = np.zeros(5)
    rotor_com = np.zeros(5)
    rotor_icm = np.zeros(5)
    stator_mass = np.zeros(5)
    stator_com = np.zeros(5)
    stator_icm = np.zeros(5)
    P = N + 2
    link_u0 = np.zeros((5, P))
    link_ux = np.zeros((5, P))
    link_upsi = np.zeros((5, P, N))
    link_w = np.zeros((5, P))
    psi_tip = np.zeros((5, N))
    dpsi_tip = np.zeros((5, N))
    bases = []
    K_blocks = []
    for b, (rotor, link, stator) in flex.items():
        rotor_length[b] = rotor.length
        tip_x[b] = rotor.length + link.length
        stator_length[b] = stator.length
        rotor_mass[b] = rotor.mass
        rotor_com[b] = rotor.first_moment / rotor.mass
        rotor_icm[b] = rotor.second_moment - rotor.first_moment**2 / rotor.mass
        stator_mass[b] = stator.mass
        stator_com[b] = stator.first_moment / stator.mass
        stator_icm[b] = stator.second_moment - stator.first_moment**2 / stator.mass
        rho = link.mass / link.length
        # The tip-body data is used only by bases that need it ("loaded").
        tip = TipBody(stator.mass, stator.first_moment, stator.second_moment)
        bas = make_basis(basis_name, link.length, N, tip=tip, mass_per_length=rho, EI=link.EI)
        if check_conditioning and N:
            cond = bas.modal_integrals(1.0, 1.0).condition_number  # cond(rho W) = cond(W)
            if not cond <= ILL_CONDITIONED:
                raise ValueError(
                    f"basis {basis_name!r} with {N} functions per link is ill-conditioned (condition number "
                    f"{cond:.1e} of a link's mass matrix, above {ILL_CONDITIONED:.0e}): the frequencies would "
                    "lose most of their digits; use basis 'legendre' (the same span, orthogonal) or fewer "
                    "functions per link"
                )
        bases.append(bas)
        u0, ux, upsi, w = _virtual_link_points(bas, rho, rotor.length, P)
        link_u0[b], link_ux[b], link_upsi[b], link_w[b] = u0, ux, upsi, w
        psi_tip[b] = bas.tip_values()
        dpsi_tip[b] = bas.tip_slopes()
        K_blocks.append(np.asarray(bas.modal_integrals(rho, link.EI).stiffness, dtype=float))
    # The payload as a rigid "rotor" spanning the whole body.
    rotor_length[PAYLOAD] = pay.length
    tip_x[PAYLOAD] = pay.length
    rotor_mass[PAYLOAD] = pay.mass
    rotor_com[PAYLOAD] = pay.first_moment / pay.mass
    rotor_icm[PAYLOAD] = pay.second_moment - pay.first_moment**2 / pay.mass
    body_length = tip_x + stator_length

    K_ee = np.zeros((4 * N, 4 * N))
    for k, Kb in enumerate(K_blocks):
        K_ee[k * N:(k + 1) * N, k * N:(k + 1) * N] = Kb

    n_pad = 6 + 5 * N
    slot = lambda b: slice(6 + b * N, 6 + (b + 1) * N)  # noqa: E731
    A = np.zeros((5, n_pad))
    A_tip = np.zeros((5, n_pad))
    for b in range(5):
        A[b, : b + 1] = 1.0
        for k in range(b):
            A[b, slot(k)] = dpsi_tip[k]
        A_tip[b] = A[b]
        A_tip[b, slot(b)] += dpsi_tip[b]
    # Backwards from the ground at joint 6 (beta_6 = 0):
    # beta_5 = -theta_6 - v_5', beta_4 = beta_5 - theta_5 - v_4', beta_3 = beta_4 - theta_4.
    A_back = np.zeros((5, n_pad))
    A_back[4, 5] = -1.0
    A_back[4, slot(4)] = -dpsi_tip[4]
    A_back[3] = A_back[4]
    A_back[3, 4] -= 1.0
    A_back[3, slot(3)] -= dpsi_tip[3]
    A_back[2] = A_back[3]
    A_back[2, 3] -= 1.0

    keep = np.concatenate([np.arange(6)] + [np.arange(6 + b * N, 6 + (b + 1) * N) for b in FLEX_BODIES])

    E = np.zeros((5, N, n_pad))
    for b in range(5):
        E[b, np.arange(N), 6 + b * N + np.arange(N)] = 1.0

    j1 = np.asarray(params.base.joint1_position, dtype=float)
    j6 = np.asarray(params.base.joint6_position, dtype=float)
    return Rig(
        params=params,
        basis_name=basis_name,
        N=N,
        bases=tuple(bases),
        rotor_length=rotor_length,
        tip_x=tip_x,
        stator_length=stator_length,
        body_length=body_length,
        rotor_mass=rotor_mass,
        rotor_com=rotor_com,
        rotor_inertia_cm=rotor_icm,
        stator_mass=stator_mass,
        stator_com=stator_com,
        stator_inertia_cm=stator_icm,
        link_u0=link_u0,
        link_ux=link_ux,
        link_upsi=link_upsi,
        link_w=link_w,
        psi_tip=psi_tip,
        dpsi_tip=dpsi_tip,
        K_ee=K_ee,
        motor_inertia=np.asarray(params.motors.rotor_inertia, dtype=float),
        joint1_position=j1,
        joint6_position=j6,
        payload_com=float(rotor_com[PAYLOAD]),
        payload_length=float(pay.length),
        elbow_outward=(params.elbows.arm1 == "outward", params.elbows.arm2 == "outward"),
        A=A,
        A_tip=A_tip,
        A_back=A_back,
        keep=keep,
        E=E,
    )
