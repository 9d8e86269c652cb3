"""One modal analysis at one pose, against Table 3: what ``drake-flexloop modes`` reports.

:func:`modes_report` turns a :class:`~drake_flexloop.model.modal.ModalAnalysis`
(eq. 22) into one JSON-ready dict: the closed-loop frequencies against the
paper's Table 3, the nodal qualities J_alpha of eq. (55) and the Lemma 2
residual of eq. (34); :func:`modes_table` prints it as plain text. The
figures (Figs. 4-7) are drawn from :mod:`drake_flexloop.analysis.modal_sweeps`
by :mod:`drake_flexloop.plots.modal_figures`.

Units: frequencies in Hz, the pose in m, m, rad; J_alpha and the relative
errors are dimensionless.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_EXPERIMENT_HZ, PAPER_TABLE3_HZ
from drake_flexloop.model.modal import ModalAnalysis

__all__ = ["TABLE_ROWS", "modes_report", "modes_table"]

#: Rows (modes, lowest first) of :func:`modes_table`.
TABLE_ROWS = 8


def modes_report(ma: ModalAnalysis, model: str) -> dict[str, Any]:
    """The JSON-ready summary of one modal analysis ``ma`` of the model file named ``model``: basis, N, the pose
    ``rho``, the frequencies (Hz), J_alpha (55), the Lemma 2 residual (34), Table 3 (numerical and experimental
    columns, Hz) and the relative difference of the first frequencies from its numerical column."""
    f = np.asarray(ma.frequencies_hz, dtype=float)
    k = min(len(f), len(PAPER_TABLE3_HZ))
    table3 = np.asarray(PAPER_TABLE3_HZ[:k])
    return {
        "model": model,
        "basis": ma.rig.basis_name,
        "modes_per_link": ma.rig.N,
        "n_elastic_modes": ma.rig.n_e,
        "rho": [float(v) for v in ma.rho],
        "frequencies_hz": f.tolist(),
        "nodal_quality": np.asarray(ma.nodal_quality, dtype=float).tolist(),
        "lemma2_residual": float(ma.lemma2_residual),
        "paper_table3_hz": list(PAPER_TABLE3_HZ),
        "paper_table3_experiment_hz": list(PAPER_TABLE3_EXPERIMENT_HZ),
        "relative_error_vs_table3": ((f[:k] - table3) / table3).tolist(),
    }


def modes_table(report: dict[str, Any], *, command: str, rows: int = TABLE_ROWS) -> str:
    """Plain-text table of a :func:`modes_report`: a heading line starting with ``command``, the pose and the
    Lemma 2 residual, then per mode (the first ``rows``) its frequency, Table 3's, the relative difference and
    J_alpha."""
    out = [
        f"{command}: {report['model']}, basis {report['basis']}, "
        f"{report['modes_per_link']} modes per link ({report['n_elastic_modes']} elastic modes)",
        "rho = [{:g}, {:g}, {:g}] (m, m, rad); Lemma 2 residual (eq. 34) = {:.4f}".format(
            *report["rho"], report["lemma2_residual"]
        ),
        "",
        f"{'mode':>4}  {'freq (Hz)':>10}  {'Table 3 (Hz)':>12}  {'rel. diff':>9}  {'J_alpha (eq. 55)':>16}",
    ]
    f, J = report["frequencies_hz"], report["nodal_quality"]
    t3, rel = report["paper_table3_hz"], report["relative_error_vs_table3"]
    n = min(rows, len(f))
    for a in range(n):
        ref = f"{t3[a]:12.1f}" if a < len(rel) else f"{'-':>12}"
        diff = f"{100 * rel[a]:+8.1f}%" if a < len(rel) else f"{'-':>9}"
        out.append(f"{a + 1:4d}  {f[a]:10.3f}  {ref}  {diff}  {J[a]:16.4f}")
    if len(f) > n:
        out.append(f"(modes {n + 1}-{len(f)} not shown; --json lists all)")
    return "\n".join(out)
