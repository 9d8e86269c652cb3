"""Analysis: LTI tools, positive-real tests, the analysis diagram of eq. (29),
the closed-loop study, passivity maps, the sweeps behind Figs. 4-7
(``modal_sweeps``), the convergence of the frequencies with modes per link
(``frequency_convergence``) and the comparison of the bases (``basis_convergence``).

Returns data only; figures are drawn by :mod:`drake_flexloop.plots`.
"""
