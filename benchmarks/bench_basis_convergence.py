"""Convergence of the first eight closed-loop frequencies with the shape functions per link (issue #6).

Runs :func:`drake_flexloop.analysis.basis_convergence.convergence_study` for every
registered basis at 1..40 functions per link, prints progress on stderr and
writes ``docs/basis_convergence.md`` (tables, converged values, the
recommendation) and ``docs/basis_convergence.png`` (the figure). Run from
anywhere: paths are relative to the repository root.
"""

import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from drake_flexloop.analysis.basis_convergence import convergence_study, format_report  # noqa: E402
from drake_flexloop.plots import save  # noqa: E402
from drake_flexloop.plots.convergence_figures import basis_convergence_figure  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent
DOC = REPO_ROOT / "docs" / "basis_convergence.md"
FIGURE = DOC.with_suffix(".png")


def main() -> int:
    start = time.perf_counter()
    study = convergence_study(progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    save(basis_convergence_figure(study), FIGURE)
    DOC.write_text(format_report(study, figure=FIGURE.name))
    elapsed = time.perf_counter() - start
    for basis in study.bases:
        print(f"{basis:>20}: max error, first six at N = 2: {100 * study.error_at(basis, 2, 6):.3g} %; "
              f"first eight at N = 4: {100 * study.error_at(basis, 4, 8):.3g} %")
    print(f"wrote {DOC.relative_to(REPO_ROOT)} and {FIGURE.relative_to(REPO_ROOT)} in {elapsed:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
