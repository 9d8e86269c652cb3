"""The paper's control formulas: gains of eq. (56), reference trajectories
of Section 6, the mu-tip of eqs. (7)-(9) and the load sharing of eq. (28).

Depends on :mod:`drake_flexloop.model` only; the Drake systems of
:mod:`drake_flexloop.systems` call these functions.
"""
