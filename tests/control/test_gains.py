"""Tests of drake_flexloop.control.gains: the gain rule of eq. (56) and its feasibility range."""

import numpy as np
import pytest

from drake_flexloop.control.gains import BRANCHES, gains_from_eq56

M_P = np.array([15.7, 15.7, 0.537])  # the paper's controller payload model
OMEGA_C = 2.3  # rad/s, the paper's


@pytest.mark.parametrize("branch", BRANCHES)
@pytest.mark.parametrize("zeta", [1.0, 1.05, 1.5, 3.0, 50.0])
def test_gains_satisfy_eq56(zeta, branch):
    """Both equations of (56) hold per axis, with diagonal positive gains, on either branch."""
    Lambda, K_d = gains_from_eq56(M_P, OMEGA_C, zeta, branch=branch)
    MP = np.diag(M_P)
    for G in (Lambda, K_d):
        assert G.shape == (3, 3)
        np.testing.assert_array_equal(G, np.diag(np.diag(G)))
        assert np.all(np.diag(G) > 0)
    # Round-off only (a few ulps of numbers of order 100).
    np.testing.assert_allclose(K_d @ Lambda, OMEGA_C**2 * MP, rtol=1e-13)
    np.testing.assert_allclose(K_d + MP @ Lambda, 2 * zeta * OMEGA_C * MP, rtol=1e-13)


def test_zeta_one_is_the_nearest_feasible_point():
    """At zeta = 1 the two roots coincide: Lambda = Omega_c and K_d = Omega_c M_P (docs/model.md section 6)."""
    for branch in BRANCHES:
        Lambda, K_d = gains_from_eq56(M_P, OMEGA_C, 1.0, branch=branch)
        np.testing.assert_allclose(Lambda, OMEGA_C * np.eye(3), rtol=1e-15)
        np.testing.assert_allclose(K_d, OMEGA_C * np.diag(M_P), rtol=1e-15)


def test_default_branch_puts_the_smaller_root_in_lambda():
    """For zeta > 1 the default branch has Lambda < K_d / M_P, the other branch swaps the roots."""
    zeta = 1.5
    L_s, K_s = gains_from_eq56(M_P, OMEGA_C, zeta)
    L_l, K_l = gains_from_eq56(M_P, OMEGA_C, zeta, branch="large_lambda")
    k_s = np.diag(K_s) / M_P
    assert np.all(np.diag(L_s) < k_s)
    np.testing.assert_allclose(np.diag(L_l), k_s, rtol=1e-14)
    np.testing.assert_allclose(np.diag(K_l) / M_P, np.diag(L_s), rtol=1e-14)
    # the roots of x^2 - 2 zeta Omega_c x + Omega_c^2
    r = OMEGA_C * (zeta + np.array([-1.0, 1.0]) * np.sqrt(zeta**2 - 1))
    np.testing.assert_allclose([L_s[0, 0], k_s[0]], r, rtol=1e-14)


@pytest.mark.parametrize("zeta", [0.4, 0.999999, 0.0, -1.0])
def test_zeta_below_one_raises_clearly(zeta):
    """zeta < 1 has no real solution of (56): the error names zeta, the range and the way out."""
    with pytest.raises(ValueError) as info:
        gains_from_eq56(M_P, OMEGA_C, zeta)
    msg = str(info.value)
    assert "zeta" in msg and "zeta >= 1" in msg
    assert "0.4 is infeasible" in msg
    assert "zeta = 1" in msg and "Lambda = Omega_c" in msg and "K_d = Omega_c M_P" in msg


def test_boundary_from_both_sides():
    """The feasibility boundary is exactly zeta = 1: 1 passes and 1 - 1e-12 fails."""
    gains_from_eq56(M_P, OMEGA_C, 1.0)
    with pytest.raises(ValueError, match="zeta"):
        gains_from_eq56(M_P, OMEGA_C, 1.0 - 1e-12)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(M_P=M_P, Omega_c=0.0, zeta=1.0), "Omega_c"),
        (dict(M_P=M_P, Omega_c=-2.3, zeta=1.0), "Omega_c"),
        (dict(M_P=M_P, Omega_c=float("nan"), zeta=1.0), "Omega_c"),
        (dict(M_P=[15.7, 0.0, 0.537], Omega_c=2.3, zeta=1.0), "M_P"),
        (dict(M_P=[15.7, -15.7, 0.537], Omega_c=2.3, zeta=1.0), "M_P"),
        (dict(M_P=[15.7, 15.7], Omega_c=2.3, zeta=1.0), "M_P"),
        (dict(M_P=np.ones((3, 3)), Omega_c=2.3, zeta=1.0), "M_P"),
    ],
)
def test_bad_arguments_raise(kwargs, word):
    """A non-positive bandwidth or payload model raises a ValueError naming the parameter."""
    with pytest.raises(ValueError, match=word):
        gains_from_eq56(**kwargs)


def test_unknown_branch_raises():
    """An unknown branch name raises and lists the valid ones."""
    with pytest.raises(ValueError, match="small_lambda"):
        gains_from_eq56(M_P, OMEGA_C, 1.5, branch="fast")


def test_diagonal_matrix_M_P_is_accepted():
    """M_P given as a diagonal (3, 3) matrix gives the same gains as its diagonal."""
    a = gains_from_eq56(np.diag(M_P), OMEGA_C, 1.2)
    b = gains_from_eq56(M_P, OMEGA_C, 1.2)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
