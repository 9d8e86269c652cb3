"""Sweeps: grids and random samples of simulations, passivity points and closed-loop verdicts, run on Dask.

:mod:`~drake_flexloop.sweeps.spec` loads a sweep file, :mod:`~drake_flexloop.sweeps.points`
computes one point, :mod:`~drake_flexloop.sweeps.runner` runs them all into one table.
"""

from drake_flexloop.sweeps.runner import read_results, run_sweep
from drake_flexloop.sweeps.spec import Sweep, SweepFileError, load_sweep, load_sweep_text

__all__ = ["run_sweep", "read_results", "load_sweep", "load_sweep_text", "Sweep", "SweepFileError"]
