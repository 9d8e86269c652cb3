"""The assumed-mode bases of a uniform Euler-Bernoulli link, built by name: :func:`make_basis`.

Each flexible link of the rig (Damaren, IJRR 19(3), 2000, Section 6; docs/model.md
section 4) bends in the plane with transverse deflection
v(x, t) = sum_i q_i(t) psi_i(x), 0 <= x <= l, in an assumed-mode basis
psi_1..psi_n. The paper discretises with "the exact cantilevered free bending
modes of a uniform beam", two per link for simulation and ten per link for
the eigenproblem (22). :func:`make_basis` builds a basis by name from the
registry (the ``basis`` option, ``flexibility.basis`` of
``models/testbed.yaml``); each name's class lives in a module of its family:

==========================  ==================================================
``clamped_free``            the paper's exact clamped-free modes (default):
                            :class:`~drake_flexloop.model.beam_modes.ClampedFreeBasis`
``clamped_free_static``     static tip-moment and tip-force shapes, then
                            clamped-free modes:
                            :class:`~drake_flexloop.model.tip_shape_bases.ClampedFreeStaticBasis`
``craig_bampton``           static tip shapes, then clamped-clamped modes:
                            :class:`~drake_flexloop.model.tip_shape_bases.CraigBamptonBasis`
``loaded``                  exact modes of the link carrying its stator as a
                            tip body (needs ``tip`` and ``mass_per_length``):
                            :class:`~drake_flexloop.model.loaded_cantilever.LoadedCantileverBasis`
``polynomial``              monomials (x / l)^(i+1), the paper's open-chain
                            choice: :class:`~drake_flexloop.model.polynomial_bases.PolynomialBasis`
``legendre``                the same polynomial space, well conditioned:
                            :class:`~drake_flexloop.model.polynomial_bases.LegendreBasis`
==========================  ==================================================

Every basis implements :class:`~drake_flexloop.model.shape_basis.ShapeBasis`
(which also holds the registry, :func:`~drake_flexloop.model.shape_basis.register_basis`).
The kinematics, dynamics and modal analysis use a basis only through its tip
values and slopes and its
:class:`~drake_flexloop.model.modal_integrals.ModalIntegrals`, so every basis
works there unchanged. ``docs/basis_convergence.md`` compares their
convergence in the closed loop (issue #6).

This module imports every family's module, so that all the bases are
registered before :func:`make_basis` or :func:`available_bases` is called.
``ShapeBasis`` and ``ClampedFreeBasis`` stay importable from here too, where
the user's guide (docs/guide.md) has named them.
"""

from __future__ import annotations

# Importing the modules of the bases registers them (their classes carry @register_basis).
from drake_flexloop.model import loaded_cantilever, polynomial_bases, shape_basis, tip_shape_bases  # noqa: F401
from drake_flexloop.model.beam_modes import ClampedFreeBasis
from drake_flexloop.model.shape_basis import ShapeBasis, TipBody

__all__ = ["ClampedFreeBasis", "ShapeBasis", "available_bases", "make_basis"]


def available_bases() -> tuple[str, ...]:
    """Registered basis names, sorted."""
    return tuple(sorted(shape_basis._BASES))


def make_basis(
    name: str,
    length: float,
    n: int,
    *,
    tip: TipBody | None = None,
    mass_per_length: float | None = None,
    EI: float | None = None,
) -> ShapeBasis:
    """Build a registered assumed-mode basis by name (the ``basis`` model option).

    Parameters
    ----------
    name : str
        Registry name: ``"clamped_free"`` (the paper's choice, the default of
        ``models/testbed.yaml``), ``"clamped_free_static"``, ``"craig_bampton"``,
        ``"loaded"`` or ``"polynomial"``; see :func:`available_bases`.
    length : float
        Link length l, m.
    n : int
        Number of shape functions per link (paper: 2 for simulation, 10 for
        the eigenproblem (22)).
    tip : TipBody, optional
        The rigid body clamped to the link tip (the rig's stator), its
        moments about the tip. Used by ``"loaded"``, ignored by the others.
    mass_per_length : float, optional
        rho of the link, kg/m. Used by ``"loaded"`` (with ``tip``), ignored
        by the others.
    EI : float, optional
        Flexural rigidity, N m^2. No basis shape depends on it (the mode
        shapes of a uniform beam depend on EI only through the frequency);
        accepted so that callers can pass the whole link description.

    Raises
    ------
    ValueError
        If ``name`` is not registered (the message lists the valid names),
        or the basis needs ``tip`` and ``mass_per_length`` and they are missing.
    """
    try:
        cls = shape_basis._BASES[name]
    except (KeyError, TypeError):
        valid = ", ".join(repr(b) for b in available_bases())
        raise ValueError(f"unknown basis {name!r}; valid values of basis: {valid}") from None
    return cls.from_options(length, n, tip=tip, mass_per_length=mass_per_length, EI=EI)
