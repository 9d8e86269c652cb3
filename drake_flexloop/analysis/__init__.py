"""Analysis: LTI tools, positive-real tests, the analysis diagram of eq. (29),
the closed-loop study, passivity maps and basis convergence.

Returns data only; figures are drawn by :mod:`drake_flexloop.plots`.
"""
