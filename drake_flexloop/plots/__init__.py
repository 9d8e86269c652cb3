"""Figures: the paper's Figs. 4-12, passivity and convergence figures, and the
Meshcat animation. Every figure is written by :func:`drake_flexloop.plots.save`.

The figure functions take the data that :mod:`drake_flexloop.analysis` and
:mod:`drake_flexloop.experiments` compute and only draw it; they build their
figures without pyplot, so they need no GUI backend and leave no global state.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["DEFAULT_DPI", "save"]

#: Resolution of the PNG files, dots per inch, unless a caller asks for another.
DEFAULT_DPI = 110


def save(fig: Figure, path: str | os.PathLike[str], *, dpi: int = DEFAULT_DPI) -> Path:
    """Write ``fig`` to a file, creating missing parent directories.

    A figure that pyplot manages (one made with ``plt.subplots``) is closed
    afterwards, so that it does not stay in pyplot's registry; the package's
    own figures are built without pyplot and need no closing.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        Output file; the format follows its suffix (``.png`` everywhere in
        the package).
    dpi : int, optional
        Resolution in dots per inch (default :data:`DEFAULT_DPI`).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    if getattr(fig.canvas, "manager", None) is not None:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path
