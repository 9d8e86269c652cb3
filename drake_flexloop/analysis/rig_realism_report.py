"""The rig-realism study's report: ``rig_realism.md``, ``rows.json`` and the figures, from the rows.

The texts of the study's set, which
:func:`drake_flexloop.plots.rig_realism_figures.write_report` writes from the
:class:`~drake_flexloop.analysis.rig_realism.StudyRow` rows of
:func:`~drake_flexloop.analysis.rig_realism.run_cells`:

* ``rig_realism.md``: what was run (the machine-independent facts: the
  scenarios, N, the variants and their pieces, the fixed settings), one table
  per scenario (rows the variants, columns N, each cell the nonlinear
  verdict and the linear growth rate, :func:`cell_text`), the hypothesis of
  the fs/4 amplitude effect with the numbers that test it, the encoder
  sensitivity table, and the count of agreements of the linear and the
  nonlinear verdicts. Every number in it is read from the rows.
* ``rows.json``: every row as a dict (``rows`` the matrix, ``sensitivity``
  the encoder-resolution cells), the scenarios, N, the variants, the wall
  time and the provenance given (:func:`rows_document`).
* the figures of :mod:`drake_flexloop.plots.rig_realism_figures`
  (:func:`figure_files` names them).

``drake-flexloop realism`` runs the study and calls ``write_report``;
``docs/rig_realism.md`` is the Markdown of that set with ``figure_dir =
"rig_realism/"`` (the figures and ``rows.json`` in ``docs/rig_realism/``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from drake_flexloop.analysis.rig_realism import StudyRow, physics_pieces, variants

__all__ = ["REPORT_FILE", "ROWS_FILE", "REGENERATE", "final_verdicts", "cell_text", "growth_text", "figure_files",
           "rows_document", "report_markdown", "linear_vs_nonlinear", "progress_text"]

REPORT_FILE = "rig_realism.md"
ROWS_FILE = "rows.json"
#: The command that regenerates the repository's copy (docs/rig_realism.md, docs/rig_realism/).
REGENERATE = "drake-flexloop realism --out build/realism --workers 1"

#: The fixed paragraph on the fs/4 amplitude effect (the hypothesis the tables test).
FS4_HYPOTHESIS = (
    "**The fs/4 amplitude effect (the hypothesis these tables test).** Without the rate filters (variant "
    "`rig - rate filters`: the rig's hardware, damping and the amplifier, and the paper's plain differencing; and "
    "`rig - strain_rate_filter`) the linear loop can be stable, yet the gauge noise, differenced at "
    "the 1 kHz sample rate, drives torque chatter near a quarter of the sample rate (250 Hz). The hypothesis: "
    "that chatter, not a linear instability, grows large enough for the nonlinear run to diverge after about "
    "a second at N >= 4, so the linear verdict is stable and the nonlinear one diverged, while the rig set (with the "
    "filter) runs to the end. The numbers below, read from the rows, say whether it holds."
)


# ---------------------------------------------------------------------------
# Cell text
# ---------------------------------------------------------------------------


def _g3(x: float) -> str:
    return f"{x:.3g}"


def growth_text(g: float | None) -> str:
    """The linear growth rate as printed in the tables, ``"g = -0.547 /s"`` (``"g = n/a"`` if not computed)."""
    return "g = n/a" if g is None else f"g = {g:+.3g} /s"


def verdict_text(row: StudyRow) -> str:
    """The nonlinear verdict: ``"ok 16.3 mm / 4.36 N m"`` (RMS x-y error, torque chatter), ``"diverged 0.803 s"``,
    ``"failed"`` (with the time if known) or ``"not run"``."""
    if row.status == "ok":
        return f"ok {_g3(row.rms_error_mm)} mm / {_g3(row.torque_chatter_nm)} N m"
    if row.status == "diverged":
        return f"diverged {_g3(row.diverged_at_s)} s"
    if row.status == "failed":
        return "failed" + (f" {_g3(row.diverged_at_s)} s" if row.diverged_at_s is not None else "")
    return row.status


def cell_text(row: StudyRow | None, *, growth: bool = True) -> str:
    """A table cell: :func:`verdict_text`, and ``<br>`` :func:`growth_text` (``"–"`` for a cell not in the study)."""
    if row is None:
        return "–"
    return verdict_text(row) + (f"<br>{growth_text(row.linear_growth_per_s)}" if growth else "")


def progress_text(row: StudyRow, *, default_counts: int) -> str:
    """A cell as a progress line names it: scenario, N, variant (with its encoder counts per revolution when
    they are not the rig file's ``default_counts``) and :func:`verdict_text`."""
    counts = "" if row.encoder_counts == default_counts else f", {row.encoder_counts} counts"
    return f"{row.scenario} N = {row.N} {row.variant}{counts}: {verdict_text(row)}"


# ---------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------


def figure_files(scenarios: Sequence[str], *, sensitivity: bool) -> dict[str, str]:
    """The figure files of a report: ``{key: file name}``; keys ``"stability <scenario>"``, ``"growth"`` and,
    with sensitivity rows, ``"sensitivity"``."""
    out = {f"stability {s}": f"stability_{s}.png" for s in scenarios}
    out["growth"] = "linear_growth_vs_N.png"
    if sensitivity:
        out["sensitivity"] = "encoder_sensitivity.png"
    return out


def _row_dict(row: StudyRow) -> dict[str, Any]:
    d = dataclasses.asdict(row)
    d["pieces"] = list(row.pieces)
    return d


def rows_document(rows: Sequence[StudyRow], sensitivity: Sequence[StudyRow] = (), *, scenarios: Sequence[str],
                  wall_time_s: float, duration_s: float | None = None, provenance: dict | None = None,
                  accuracy_check: Sequence[StudyRow] = ()) -> dict:
    """The JSON document of ``rows.json`` (module docstring)."""
    Ns = sorted({r.N for r in rows})
    names = [v for v in _ordered_variants(rows)]
    return {
        "study": "rig_realism",
        "scenarios": list(scenarios),
        "modes_per_link": Ns,
        "variants": {n: list(next(r.pieces for r in rows if r.variant == n)) for n in names},
        "duration_s": duration_s,
        "wall_time_s": float(wall_time_s),
        "rows": [_row_dict(r) for r in rows],
        "sensitivity": [_row_dict(r) for r in sensitivity],
        "accuracy_check": [_row_dict(r) for r in accuracy_check],
        "provenance": provenance,
    }


# ---------------------------------------------------------------------------
# The Markdown
# ---------------------------------------------------------------------------


def _ordered_variants(rows: Sequence[StudyRow]) -> list[str]:
    """The variant names of ``rows``: those of :func:`variants` in their order, then any others as met."""
    present = list(dict.fromkeys(r.variant for r in rows))
    known = [v.name for v in variants() if v.name in present]
    return known + [n for n in present if n not in known]


def _stable(row: StudyRow) -> bool | None:
    g = row.linear_growth_per_s
    return None if g is None or not math.isfinite(g) else g <= 0.0


def linear_vs_nonlinear(rows: Sequence[StudyRow]) -> dict[str, list[StudyRow]]:
    """The rows by agreement of the two verdicts.

    Keys: ``"stable, ok"`` and ``"unstable, diverged"`` (agreements),
    ``"stable, diverged"`` (linearly stable but diverged), ``"unstable, ok"``
    (linearly unstable but ran to the end), ``"no verdict"`` (not run,
    failed, or no linear growth). Linearly stable: growth rate <= 0.
    """
    out = {"stable, ok": [], "unstable, diverged": [], "stable, diverged": [], "unstable, ok": [], "no verdict": []}
    for r in rows:
        s = _stable(r)
        if s is None or r.status not in ("ok", "diverged"):
            out["no verdict"].append(r)
        else:
            out[f"{'stable' if s else 'unstable'}, {r.status}"].append(r)
    return out


def _cell_name(r: StudyRow, *, counts: bool = False) -> str:
    extra = f", {r.encoder_counts} counts" if counts else ""
    return f"{r.scenario} N = {r.N} `{r.variant}`{extra}"


def _list(rs: Sequence[StudyRow], *, counts: bool = False) -> str:
    return "; ".join(f"{_cell_name(r, counts=counts)} ({verdict_text(r)}, {growth_text(r.linear_growth_per_s)})"
                     for r in rs)


def _agreement_paragraph(rows: Sequence[StudyRow], what: str, *, counts: bool = False) -> list[str]:
    groups = linear_vs_nonlinear(rows)
    none = len(groups["no verdict"])
    agree = len(groups["stable, ok"]) + len(groups["unstable, diverged"])
    judged = agree + len(groups["stable, diverged"]) + len(groups["unstable, ok"])
    lines = [
        f"Of the {len(rows)} {what}, {judged} have both verdicts; they agree in {agree} "
        f"({len(groups['stable, ok'])} linearly stable and ran to the end, {len(groups['unstable, diverged'])} "
        f"linearly unstable and diverged) and disagree in {judged - agree}: "
        f"{len(groups['stable, diverged'])} linearly stable but diverged, {len(groups['unstable, ok'])} linearly "
        f"unstable but ran to the end. {none} {'has' if none == 1 else 'have'} no verdict to compare (not run, "
        "failed, or no linear growth rate).",
        "",
    ]
    for key, what in (("stable, diverged", "Linearly stable but diverged"),
                      ("unstable, ok", "Linearly unstable but ran to the end")):
        rs = groups[key]
        if not rs:
            continue
        per = {}
        for r in rs:
            per.setdefault(r.variant, []).append(r)
        lines += [f"{what}, by variant: " + "; ".join(
            f"`{v}` {len(vr)} (g = {_range([r.linear_growth_per_s for r in vr], lambda g: f'{g:+.3g}')} /s)"
            for v, vr in per.items()) + f". The cells: {_list(rs, counts=counts)}.", ""]
    return lines


def _range(values, fmt) -> str:
    lo, hi = min(values), max(values)
    return fmt(lo) if lo == hi else f"{fmt(lo)} to {fmt(hi)}"


def _fs4_evidence(rows: Sequence[StudyRow]) -> list[str]:
    """The numbers that test the fs/4 hypothesis: the variants without the rate filters against the rig."""
    out = []
    if any(r.variant == "rig - rate filters" for r in rows):
        out += _fs4_variant_evidence(rows, "rig - rate filters")
    return out + _fs4_variant_evidence(rows, "rig - strain_rate_filter")


def _fs4_variant_evidence(rows: Sequence[StudyRow], variant: str) -> list[str]:
    """The fs/4 numbers of one variant without a rate filter, against the rig."""
    by = {(r.scenario, r.N, r.variant): r for r in rows}
    test = [r for r in rows if r.variant == variant and r.N >= 4]
    if not test:
        return [f"(The variant `{variant}` at N >= 4 is not among the rows: the hypothesis is not tested by this "
                "set.)", ""]
    diverged = [r for r in test if r.status == "diverged"]
    stable = [r for r in test if _stable(r)]
    unstable = [r for r in test if _stable(r) is False]
    stable_div = [r for r in stable if r.status == "diverged"]
    rig_ok = [r for r in stable_div if (q := by.get((r.scenario, r.N, "rig"))) is not None and q.status == "ok"]
    text = (f"Of the {len(test)} cells of `{variant}` at N >= 4, {len(diverged)} diverged"
            + (f" (at {_range([r.diverged_at_s for r in diverged], lambda t: _g3(t) + ' s')})" if diverged else "")
            + f"; {len(stable)} are linearly stable and {len(unstable)} linearly unstable"
            + (f" (g = {_range([r.linear_growth_per_s for r in unstable], lambda g: f'{g:+.3g}')} /s)"
               if unstable else "")
            + f". Linearly stable and diverged, with the `rig` variant's run (the same cell with the filter) ok: "
            f"{len(rig_ok)}. ")
    if stable and len(rig_ok) == len(stable):
        text += "The hypothesis holds in every linearly stable cell."
    elif stable and rig_ok:
        text += "The hypothesis holds in part."
    elif stable:
        text += "The hypothesis holds in none of the linearly stable cells."
    else:
        text += ("No cell is linearly stable: this variant's linear loop is itself unstable, so its divergences do "
                 "not show the fs/4 amplitude effect (the divergence of a linearly stable loop); these rows neither "
                 "confirm nor rule it out.")
    lines = [text, ""]
    rs = [r for r in rows if r.variant == variant and r.N < 4]
    if rs:
        lines += [f"At N < 4 the same variant: {_list(rs)}.", ""]
    chatter = [(r, by.get((r.scenario, r.N, "rig"))) for r in test if r.status == "ok"]
    chatter = [(r, q) for r, q in chatter if q is not None and q.status == "ok"]
    if chatter:
        lines += [f"Cells of `{variant}` at N >= 4 that ran to the end, torque chatter against the `rig` "
                  "variant's: " + "; ".join(
                      f"{r.scenario} N = {r.N}: {_g3(r.torque_chatter_nm)} N m against {_g3(q.torque_chatter_nm)} "
                      "N m" for r, q in chatter) + ".", ""]
    return lines


def _scenario_facts(scenarios: Sequence[str], duration_s: float | None) -> list[str]:
    from drake_flexloop.experiments.scenario import load_scenario

    lines = ["| scenario | manoeuvre | C1 | mu | simulated time (s) | noise seed |", "|---|---|---|---|---|---|"]
    for name in scenarios:
        sc = load_scenario(name)
        t = sc.duration if duration_s is None else duration_s
        lines.append(f"| {name} | {sc.manoeuvre} | {sc.controller.C1:g} | {sc.controller.mu:g} | {t:g} | "
                     f"{sc.seed} |")
    return lines


def _accuracy_check_section(rows: Sequence[StudyRow], check: Sequence[StudyRow], duration_s: float | None) -> list[str]:
    """The accuracy check: each re-run cell at the file's accuracy and at the check's, with g and g T."""
    from drake_flexloop.analysis.rig_realism import CHECK_GROWTH_EXPONENT, scenario_duration

    by = {(r.scenario, r.N, r.variant): r for r in rows}
    acc_file = sorted({r.accuracy for r in rows if r.accuracy is not None})
    acc_check = sorted({r.accuracy for r in check if r.accuracy is not None})
    fmt = lambda xs: " and ".join(f"{a:.0e}".replace("e-0", "e-") for a in xs) or "n/a"  # noqa: E731
    L = ["## Integration accuracy", "",
         f"The matrix runs the discrete truth plant at the scenario files' accuracy ({fmt(acc_file)}: one substep "
         "per 1 ms sample). Its L-stable stepper damps a mode it does not resolve, so at that accuracy a loop "
         "whose instability lives in a fast mode can run to the end (docs/design.md, \"The truth plant's "
         f"integration\"). The cells below were re-run at {fmt(acc_check)}: every cell that ran to the end "
         f"although its linear growth over the run, g T, reaches {CHECK_GROWTH_EXPONENT:g} (a factor "
         f"{math.exp(CHECK_GROWTH_EXPONENT):.0f}), and the `rig` variant's cells at N = 4 and 10 as a "
         "confirmation of the experiment files' rig. Where the two disagree, the tight run is the verdict.", "",
         f"| cell | g (1/s) | g T | at {fmt(acc_file)} | at {fmt(acc_check)} |", "|---|---|---|---|---|"]
    flipped = 0
    for c in check:
        m = by.get((c.scenario, c.N, c.variant))
        g = None if m is None else m.linear_growth_per_s
        T = scenario_duration(c.scenario) if duration_s is None else float(duration_s)
        gT = "n/a" if g is None or not math.isfinite(g) else f"{g * T:+.3g}"
        L.append(f"| {c.scenario} N = {c.N} `{c.variant}` | {growth_text(g).replace('g = ', '')} | {gT} | "
                 f"{cell_text(m, growth=False)} | {cell_text(c, growth=False)} |")
        if m is not None and m.status != c.status:
            flipped += 1
    L += ["", f"{flipped} of the {len(check)} re-run cells change their verdict at {fmt(acc_check)}.", ""]
    return L


def final_verdicts(rows: Sequence[StudyRow], check: Sequence[StudyRow] = ()) -> dict[tuple, StudyRow]:
    """Each matrix cell's nonlinear verdict: the accuracy check's run where there is one, else the matrix's."""
    out = {(r.scenario, r.N, r.variant): r for r in rows}
    out.update({(c.scenario, c.N, c.variant): c for c in check})
    return out


def _conclusions(rows: Sequence[StudyRow], check: Sequence[StudyRow]) -> list[str]:
    """Which pieces the loop needs at N >= 4, read from the final verdicts and the growth rates."""
    final = final_verdicts(rows, check)
    growth = {(r.scenario, r.N, r.variant): r.linear_growth_per_s for r in rows}
    high = sorted({r.N for r in rows if r.N >= 4})
    if not high:
        return []
    L = ["## Conclusions", "",
         "Read from the rows at N >= 4 (the nonlinear verdict is the accuracy check's where a cell was re-run):", ""]
    for v in _ordered_variants(rows):
        keys = [k for k in final if k[2] == v and k[1] >= 4]
        if not keys:
            continue
        ok = [k for k in keys if final[k].status == "ok"]
        div = [k for k in keys if final[k].status == "diverged"]
        gs = [growth[k] for k in keys if growth.get(k) is not None and math.isfinite(growth[k])]
        unstable = [g for g in gs if g > 0.0]
        text = f"* `{v}`: {len(ok)} of {len(keys)} cells ran to the end"
        if div:
            text += f", {len(div)} diverged (at {_range([final[k].diverged_at_s for k in div], lambda t: _g3(t) + ' s')})"
        text += f"; linearly unstable in {len(unstable)} of {len(gs)}"
        if unstable:
            text += f" (g = {_range(unstable, lambda g: f'{g:+.3g}')} /s)"
        rms = [final[k].rms_error_mm for k in ok if final[k].rms_error_mm is not None]
        chat = [final[k].torque_chatter_nm for k in ok if final[k].torque_chatter_nm is not None]
        if rms:
            text += (f"; RMS x-y error {_range(rms, lambda x: _g3(x))} mm, torque chatter "
                     f"{_range(chat, lambda x: _g3(x))} N m")
        L.append(text + ".")
    low = [(r, final.get((r.scenario, r.N, "rig"))) for r in rows if r.variant == "paper" and r.N < 4
           and r.status == "ok"]
    low = [(p, q) for p, q in low if q is not None and q.status == "ok"]
    if low:
        L += ["", "The cost in tracking, where the paper's model runs (N < 4): RMS x-y error of `paper` against "
              "`rig`: " + "; ".join(f"{p.scenario} N = {p.N}: {_g3(p.rms_error_mm)} mm against {_g3(q.rms_error_mm)} mm"
                                    for p, q in low) + "."]
    return L + [""]


def report_markdown(rows: Sequence[StudyRow], sensitivity: Sequence[StudyRow] = (), *,
                    scenarios: Sequence[str] | None = None, duration_s: float | None = None,
                    command: str | None = None, figure_dir: str = "", rows_path: str = ROWS_FILE,
                    accuracy_check: Sequence[StudyRow] = ()) -> str:
    """The text of ``rig_realism.md`` (module docstring); ``figure_dir`` prefixes the figure links."""
    from drake_flexloop.analysis.rig_realism import default_encoder_counts, paper_params

    scenarios = list(dict.fromkeys(r.scenario for r in rows)) if scenarios is None else list(scenarios)
    Ns = sorted({r.N for r in rows})
    names = _ordered_variants(rows)
    pieces = physics_pieces()
    sens = list(sensitivity)
    figs = figure_files(scenarios, sensitivity=bool(sens))
    sensors = paper_params().sensors
    L = ["# Rig realism: which high-frequency physics keeps the paper's loop stable at N = "
         f"{', '.join(str(n) for n in Ns)}", ""]
    L += [f"Generated from the rows in [{rows_path}]({figure_dir}{ROWS_FILE}) by `{command or REGENERATE}`; "
          "every number below is read from them. The repository's copy is regenerated by "
          f"`{REGENERATE}`, then copying rows.json and the figures of build/realism into docs/rig_realism/ and "
          "writing docs/rig_realism.md as `report_markdown` (`drake_flexloop/analysis/rig_realism_report.py`) "
          "of those rows with `figure_dir=\"rig_realism/\"`: the same text, its links into rig_realism/. The "
          "study's code: `drake_flexloop/analysis/rig_realism.py`; wall time and provenance in rows.json.", ""]
    L += ["## What was run", ""]
    L += [f"Each cell is one scenario at N shape functions per link (basis of the scenario file) with one variant "
          f"of the rig's physics, on the truth plant (the discrete truth plant, stepped at the 1 ms sample period), "
          f"with the sampled sensors ({1e3 * sensors.sample_period:g} ms), the strain-gauge estimator and the "
          f"scenario's noise and seed, {default_encoder_counts()}-count encoders unless stated. Two verdicts per "
          "cell:", "",
          "* **linear**: the 1 ms sampled closed loop (`analysis/closed_loop.py`) linearised at rest at five poses "
          "spread in time along the manoeuvre; `g` is its largest growth rate max log|z|/T over them, in 1/s "
          "(g > 0: linearly unstable). Quantisation and noise are not in the linear model, so `g` does not depend "
          "on the encoder resolution.",
          "* **nonlinear**: the scenario run to its end (`ok`, with the RMS x-y tracking error of the payload in "
          "mm and the torque chatter, the RMS of the sample-to-sample change of the logged joint torques, in N m) "
          "or stopped by the divergence guard (`diverged`, at the time given). `not run`: a piece the discrete "
          "truth plant does not carry; `failed`: any other error (the message is in rows.json).", ""]
    L += _scenario_facts(scenarios, duration_s) + [""]
    L += ["Physics pieces (values of models/rig.yaml for the rig set; docs/model.md sections 11, 15-18):", "",
          "| piece | what |", "|---|---|"]
    L += [f"| {p.name} | {p.description} |" for p in pieces.values()] + [""]
    L += ["Variants:", "", "| variant | pieces on |", "|---|---|"]
    for n in names:
        ps = next(r.pieces for r in rows if r.variant == n)
        L.append(f"| `{n}` | {', '.join(ps) if ps else '(none: the paper model, models/testbed.yaml)'} |")
    L.append("")
    L += ["## Results by scenario", "",
          "Each cell: the nonlinear verdict (`ok` RMS error / torque chatter, or `diverged` time) and the linear "
          "growth rate g.", ""]
    by = {(r.scenario, r.N, r.variant): r for r in rows}
    for s in scenarios:
        L += [f"### {s}", "", "| variant | " + " | ".join(f"N = {n}" for n in Ns) + " |",
              "|---|" + "---|" * len(Ns)]
        for v in names:
            L.append(f"| `{v}` | " + " | ".join(cell_text(by.get((s, n, v))) for n in Ns) + " |")
        L += ["", f"![stability map, {s}]({figure_dir}{figs[f'stability {s}']})", ""]
    L += [f"![linear growth rate against N]({figure_dir}{figs['growth']})", ""]
    L += ["## The fs/4 amplitude effect", "", FS4_HYPOTHESIS, ""]
    L += _fs4_evidence(rows)
    if sens:
        counts = sorted({r.encoder_counts for r in sens})
        keys = list(dict.fromkeys((r.scenario, r.N, r.variant) for r in sens))
        sby = {(r.scenario, r.N, r.variant, r.encoder_counts): r for r in sens}
        L += ["## Encoder resolution", "",
              "The same cells at other encoder resolutions (counts per revolution). The linear growth rate is one "
              "per row: the linear model has no quantisation, so it is the same at every resolution.", "",
              "| cell | g (1/s) | " + " | ".join(f"{k} counts" for k in counts) + " |",
              "|---|---|" + "---|" * len(counts)]
        for key in keys:
            gs = {sby[(*key, k)].linear_growth_per_s for k in counts if (*key, k) in sby}
            g = next(iter(gs)) if len(gs) == 1 else None
            L.append(f"| {key[0]} N = {key[1]} `{key[2]}` | {'n/a' if g is None else f'{g:+.3g}'} | "
                     + " | ".join(cell_text(sby.get((*key, k)), growth=False) for k in counts) + " |")
        L += ["", f"![tracking error and torque chatter against encoder counts]({figure_dir}{figs['sensitivity']})",
              ""]
    if accuracy_check:
        L += _accuracy_check_section(rows, accuracy_check, duration_s)
    L += _conclusions(rows, accuracy_check)
    L += ["## Linear against nonlinear", ""]
    L += _agreement_paragraph(rows, "cells of the matrix (at the files' accuracy)")
    if sens:
        L += _agreement_paragraph(sens, "cells of the encoder-resolution runs", counts=True)
    return "\n".join(L).rstrip() + "\n"
