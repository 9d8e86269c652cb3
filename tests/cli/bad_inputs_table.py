"""Print the bad-input cases of test_cli_bad_inputs.py as a Markdown table: command | exit status | stderr.

Run by hand from the repository root::

    .venv/bin/python tests/cli/bad_inputs_table.py > build/bad_inputs.md

Each case runs as the tests run it, in a work folder of its own holding the
input files (``make_inputs``) that is the working directory, so the commands
read as typed there; the Ctrl-C cases send SIGINT to a fresh process. The
first line of stderr that is not a progress line is shown.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import test_cli_bad_inputs as t  # noqa: E402


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def main() -> int:
    rows = []
    for case in t.CASES:
        with tempfile.TemporaryDirectory() as tmp:
            w = Path(tmp) / "work"
            w.mkdir()
            t.make_inputs(w)
            with t.arranged(case, w) as argv:
                status, _, err = t.run_cli(argv, w, fresh_process=case.fresh_process)
            lines = t.error_lines(err) or [""]
            first = lines[0].replace(str(w) + "/", "").replace(str(w), ".")
            ok = status == case.status and len(lines) == 1 and all(n in lines[0] for n in case.needles)
            rows.append((case.command(), status, first, ok))
    for argv, ready, command in (
        (["simulate", t.X, "--plant", "truth", "--duration", "100", "--no-figures", "--out", "out"], " t = ",
         "simulate"),
        (["modes", "--modes-per-link", "4", "--sweep-points", "400", "--out", "modes"], "Fig. 5 sweep", "modes"),
    ):
        with tempfile.TemporaryDirectory() as tmp:
            status, err = t._interrupt_after(argv, Path(tmp), ready)
            last = t.error_lines(err)[-1]
            ok = status == 130 and "Traceback" not in err and last == f"drake-flexloop {command}: interrupted"
            rows.append((f"drake-flexloop {' '.join(argv)}  (Ctrl-C after the first progress line)", status, last, ok))
    print("| # | command | exit | first line of stderr |")
    print("|---:|---|---:|---|")
    for i, (command, status, first, ok) in enumerate(rows, 1):
        mark = "" if ok else " **(unexpected)**"
        print(f"| {i} | `{_cell(command)}` | {status}{mark} | {_cell(first)} |")
    bad = sum(not ok for *_, ok in rows)
    print(f"\n{len(rows)} cases, {bad} unexpected", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
