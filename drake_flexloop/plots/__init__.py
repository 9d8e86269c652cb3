"""Figures: the paper's Figs. 4-12, passivity and convergence figures, and the
Meshcat animation. Every figure is written by :func:`drake_flexloop.plots.save`.
"""
