"""Sweep files: what each point of a sweep computes, over which axes, as a grid or as random samples.

A sweep file (YAML, loaded strictly: an unknown key, an empty range, an
override the computation does not take is an error naming the field)::

    name: smoke
    compute: passivity        # passivity | simulate | closed_loop
    fixed:                    # the settings every point shares
      modes_per_link: 2
      zeta_s: 0.01
    axes:                     # what varies
      mu: {start: 0.5, stop: 1.0, num: 5}   # num values, ends included (spacing: log for geometric)
      x: [-0.35, -0.25]                     # a list
    sampling: grid            # grid: every combination; random: ``samples`` draws
    samples: 200              # random only: how many points
    seed: 1                   # random only: the draws' seed
    batch_size: auto          # points per task (auto: from the point's cost)
    figure: nu_vs_mu          # optional, drawn from the table (FIGURES)

With ``sampling: random`` an axis is a distribution: ``{uniform: [low,
high]}``, ``{normal: [mean, std]}``, ``{choice: [a, b, ...]}`` (or a plain
list, drawn from with equal weights), or a range (drawn from its values).
``seed`` fixes the draws, so the same file gives the same points.

The settings each computation takes (:data:`OVERRIDES`; units SI):

* ``passivity``: the passivity index of the truth plant's mu-tip output at
  a pose (:func:`drake_flexloop.analysis.passivity_maps.map_point`):
  ``model``, ``modes_per_link``, ``basis``, ``mu``, ``C1``, ``zeta_s`` (the
  modal damping added), the payload pose ``x``, ``y`` (m), ``phi`` (rad; a
  component not given is the model's reference pose, Table 3's [-0.3, 0.8, 0]),
  ``payload_scale`` (eps_P of Lemma 3), ``EI_scale`` (the links' bending
  stiffness factor) and ``confirm``: ``lmi`` (the KYP LMI and the
  Hamiltonian test confirm the index; the default) or ``hamiltonian`` (the
  Hamiltonian test alone, for large maps: the SDP is half of a point at N = 2),
  and ``method``: ``linearize`` (G(s) from Drake's linearisation of the
  analysis diagram; the default) or ``modal`` (eq. 29 from the modes of
  eq. 22: the same G(s) at a tenth of the cost).
* ``simulate``: one run of a scenario (:func:`~drake_flexloop.experiments.simulation.run_scenario`)
  with its overrides: ``scenario`` (a name or file), ``plant``,
  ``sensors``, ``noise``, ``seed`` (the noise seed), ``feedforward`` and
  ``reference`` (docs/tracking.md),
  ``modes_per_link``, ``basis``, ``C1``, ``mu``, ``duration``,
  ``estimator``, ``model``, and the parameter errors ``payload_scale`` (the
  payload's mass and moments) and ``EI_scale``: errors of the plant alone,
  the controller keeps its nominal ``M_P`` (the model file's
  ``controller.M_P``). ``nu_zeta_s`` adds each run's passivity index ``nu``:
  that of the truth plant of the point's rig at the run's start pose, mu
  and C1, linearised undamped (as every passivity point) with that modal
  damping ratio added: it stands for the rig's own damping.
* ``closed_loop``: the linearised closed loop's verdict at mu and the
  largest stable mu (:func:`~drake_flexloop.analysis.passivity_maps.closed_loop_case`):
  ``model``, ``modes_per_link``, ``basis``, ``plant``, ``zeta_s``,
  ``sampled``, ``estimator``, ``mu``, ``C1``, ``x``, ``y``, ``phi``,
  ``payload_scale``, ``EI_scale``.

A point is the dict of every setting (the fixed ones and one value per
axis); its ``point_id`` is a hash of that dict, so that a rerun knows the
points it has done.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from drake_flexloop.model.strict_files import StrictFileError, StrictYamlError, cut_text, load_yaml, read_text, shown

__all__ = ["SweepFileError", "Sweep", "MAX_POINTS", "OVERRIDES", "COMPUTES", "FIGURES", "load_sweep", "load_sweep_text", "with_fixed",
           "point_id", "shipped_sweeps"]

_POSE = {"x": float, "y": float, "phi": float}
_RIG = {"model": str, "modes_per_link": int, "basis": str, "payload_scale": float, "EI_scale": float}
#: The settings each computation takes, with their types.
OVERRIDES = {
    "passivity": {**_RIG, **_POSE, "mu": float, "C1": float, "zeta_s": float, "confirm": str,
                  "method": str},
    "simulate": {"scenario": str, "plant": str, "sensors": str, "noise": bool, "seed": int, "feedforward": str,
                 "reference": str,
                 "modes_per_link": int, "basis": str, "C1": float, "mu": float, "duration": float,
                 "estimator": str, "model": str, "payload_scale": float, "EI_scale": float, "nu_zeta_s": float},
    "closed_loop": {**_RIG, **_POSE, "plant": str, "zeta_s": float, "sampled": bool, "estimator": str, "mu": float,
                    "C1": float},
}
COMPUTES = tuple(OVERRIDES)
#: The valid values of settings that have a range: (low, high, low open, high open) or a tuple of choices.
RANGES = {
    "mu": (0.0, 1.0, False, False), "C1": (0.0, 1.0, True, True), "zeta_s": (0.0, 1.0, False, True), "nu_zeta_s": (0.0, 1.0, True, True),
    "modes_per_link": (0, 200, False, False), "payload_scale": (0.0, math.inf, True, True),
    "EI_scale": (0.0, math.inf, True, True), "duration": (0.0, math.inf, True, True), "seed": (0, 2**63 - 1, False, False),
    "plant": ("design", "truth"), "sensors": ("ideal", "sampled"), "feedforward": ("paper", "full", "flexible"),
    "reference": ("rigid", "static", "dynamic", "settled"),
    "estimator": ("gauges", "exact"), "confirm": ("lmi", "hamiltonian"),
    "method": ("linearize", "modal"),
}
#: Defaults of a point's settings where the file gives none.
DEFAULTS = {
    "passivity": {"modes_per_link": 2, "mu": 0.8, "C1": 0.5, "zeta_s": 0.01},
    "simulate": {"scenario": "x_translation_c050"},
    "closed_loop": {"modes_per_link": 2, "plant": "truth", "zeta_s": 0.01, "sampled": False, "estimator": "gauges",
                    "mu": 0.8, "C1": 0.5},
}
_TOP = ("name", "compute", "description", "fixed", "axes", "sampling", "samples", "seed", "batch_size", "figure")
#: The figures a sweep file can ask for (``figure:``), drawn from its table when every point is done
#: (:mod:`drake_flexloop.plots.sweep_figures`): nu against mu, the payload scale or C1 (one curve per
#: zeta_s), nu over the payload's x-y workspace, the closed-loop study's largest stable mu per case, and a
#: Monte Carlo's error distribution and passivity indices.
FIGURES = ("nu_vs_mu", "nu_vs_payload", "nu_workspace", "nu_vs_C1", "closed_loop_study", "monte_carlo")
#: The computation each figure draws, and the settings it needs among the points' (an axis or a fixed value).
FIGURE_NEEDS = {"nu_vs_mu": ("passivity", ("mu", "zeta_s")), "nu_vs_payload": ("passivity", ("payload_scale", "zeta_s")),
                "nu_workspace": ("passivity", ("x", "y", "mu", "zeta_s")), "nu_vs_C1": ("passivity", ("C1", "zeta_s")),
                "closed_loop_study": ("closed_loop", ("plant", "zeta_s", "sampled", "estimator", "mu")),
                "monte_carlo": ("simulate", ("scenario",))}
#: The most points of a sweep (a grid's product of axis lengths, or ``samples``): each point is a dict
#: held in memory and a row of the table, so that a sweep beyond it is refused before anything is built.
MAX_POINTS = 100_000
#: The most values of a range (``num``): a random axis may draw from a range longer than the sweep.
MAX_RANGE_VALUES = 1_000_000


class SweepFileError(ValueError):
    """A sweep file that cannot be run: the message names the file, the field, its value and what is valid."""


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep: ``points`` (list of dicts, each every setting of one point) and what made them."""

    name: str
    compute: str
    description: str
    fixed: dict
    axes: dict
    sampling: str
    samples: int | None
    seed: int | None
    batch_size: int | None  # None: auto
    figure: str | None  # one of FIGURES, or None
    points: tuple
    source: str
    text: str

    @property
    def axis_names(self) -> list[str]:
        """The names of the varied settings, in the file's order."""
        return list(self.axes)


def point_id(point: dict) -> str:
    """A stable 16-hex-digit id of a point's settings (sorted JSON, SHA-256)."""
    text = json.dumps(point, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _err(source: str, field: str, message: str) -> SweepFileError:
    return SweepFileError(f"{source}: {cut_text(field)}: {message}")


def _typed(source, field, value, kind):
    """``value`` as ``kind`` (float, int, str, bool), or SweepFileError naming the field."""
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise _err(source, field, f"{shown(value)} is not true or false")
    if kind is str:
        if isinstance(value, str) and value:
            return value
        raise _err(source, field, f"{shown(value)} is not a non-empty string")
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = " (YAML reads an exponent without a point as text: write 1.0e-3, not 1e-3)"
            except ValueError:
                pass
        raise _err(source, field, f"{shown(value)} is not a number{hint}")
    if kind is int:
        if not math.isfinite(float(value)) or float(value) != int(value):
            raise _err(source, field, f"{shown(value)} is not an integer")
        return int(value)
    value = float(value)
    if not math.isfinite(value):
        raise _err(source, field, f"{shown(value)} is not finite")
    return value


def _checked(source, field, value, key):
    """``value`` of the setting ``key``, or SweepFileError naming the field, the value and the valid range."""
    valid = RANGES.get(key)
    if valid is None:
        return value
    if isinstance(valid[0], str):
        if value not in valid:
            raise _err(source, field, f"{shown(value)} is not one of {', '.join(valid)}")
        return value
    lo, hi, lo_open, hi_open = valid
    if (value <= lo if lo_open else value < lo) or (value >= hi if hi_open else value > hi):
        text = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise _err(source, field, f"{shown(value)} is out of range; valid: {text}")
    return value


def _range_values(source, field, spec, kind):
    keys = set(spec)
    if not {"start", "stop", "num"} <= keys <= {"start", "stop", "num", "spacing"}:
        raise _err(source, field, f"a range has the keys start, stop, num (and spacing); got {sorted(keys)}")
    start = _typed(source, f"{field}.start", spec["start"], float)
    stop = _typed(source, f"{field}.stop", spec["stop"], float)
    num = _typed(source, f"{field}.num", spec["num"], int)
    spacing = spec.get("spacing", "linear")
    if not 1 <= num <= MAX_RANGE_VALUES:
        raise _err(source, f"{field}.num", f"{num} is out of range; valid: an integer from 1 to {MAX_RANGE_VALUES} "
                                           "(sweeps.spec.MAX_RANGE_VALUES)")
    if kind not in (float, int):
        raise _err(source, field, "a range needs a number setting")
    if spacing not in ("linear", "log"):
        raise _err(source, f"{field}.spacing", f"{shown(spacing)} is not linear or log")
    if spacing == "log" and not (start > 0 and stop > 0):
        raise _err(source, field, f"a log range from {start:g} to {stop:g}; valid: start > 0 and stop > 0")
    if num == 1:
        values = np.array([start])
    elif spacing == "log":
        values = np.geomspace(start, stop, num)
    else:
        values = np.linspace(start, stop, num)
    if kind is int:
        if not np.all(np.abs(values - np.round(values)) <= 1e-9 * np.maximum(1.0, np.abs(values))):
            raise _err(source, field, f"the range {start:g} to {stop:g} in {num} is not integers")
        return [int(round(v)) for v in values]
    return [float(v) for v in values]


def _axis_values(source, field, spec, kind):
    """The values of a grid axis (a list or a range)."""
    if isinstance(spec, list):
        if not spec:
            raise _err(source, field, "the list is empty; valid: at least one value")
        return [_typed(source, f"{field}[{i}]", v, kind) for i, v in enumerate(spec)]
    if isinstance(spec, dict):
        return _range_values(source, field, spec, kind)
    return [_typed(source, field, spec, kind)]


def _draw(source, field, spec, kind, rng, n):
    """n draws of a random axis (a distribution, a list or a range)."""
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("uniform", "normal", "choice"):
        (dist, args), = spec.items()
        if dist == "choice":
            values = _axis_values(source, f"{field}.choice", args, kind)
            return [values[i] for i in rng.integers(0, len(values), n)]
        if kind is not float:
            raise _err(source, field, f"{dist} draws need a real-valued setting; {field.split('.')[-1]} is "
                                      f"{kind.__name__}")
        if not (isinstance(args, list) and len(args) == 2):
            raise _err(source, f"{field}.{dist}", f"{shown(args)} is not [a, b]")
        a = _typed(source, f"{field}.{dist}[0]", args[0], float)
        b = _typed(source, f"{field}.{dist}[1]", args[1], float)
        if dist == "uniform":
            if not a < b:
                raise _err(source, f"{field}.uniform", f"[{a:g}, {b:g}] is empty; valid: low < high")
            return [float(v) for v in rng.uniform(a, b, n)]
        if not b > 0:
            raise _err(source, f"{field}.normal", f"std = {b:g} is out of range; valid: > 0")
        return [float(v) for v in rng.normal(a, b, n)]
    values = _axis_values(source, field, spec, kind)
    return [values[i] for i in rng.integers(0, len(values), n)]


def _axis_length(spec) -> int:
    """The number of values of a grid axis as written (a list's length, a range's ``num``), before any is made."""
    if isinstance(spec, list):
        return len(spec)
    if isinstance(spec, dict) and isinstance(spec.get("num"), numbers.Integral) and not isinstance(spec["num"], bool):
        return max(int(spec["num"]), 1)
    return 1


def _check_grid_size(source, axes_in: dict) -> None:
    """SweepFileError when the grid of ``axes_in`` has more than MAX_POINTS points, from the axes' lengths alone."""
    lengths = {k: _axis_length(v) for k, v in axes_in.items()}
    count = math.prod(lengths.values())
    if count > MAX_POINTS:
        sizes = " x ".join(f"{k} {n}" for k, n in lengths.items())
        longest = max(lengths, key=lengths.get)
        raise _err(source, "axes", f"{count} points ({sizes}); valid: at most {MAX_POINTS} (sweeps.spec.MAX_POINTS): "
                                   f"fewer values on an axis (axes.{longest} has {lengths[longest]}), or split the "
                                   "sweep into several files")


def load_sweep_text(text: str, *, source: str = "<sweep>") -> Sweep:
    """A :class:`Sweep` from the YAML ``text`` (module docstring); SweepFileError for anything wrong."""
    try:
        data = load_yaml(text, source=source)
    except StrictYamlError as err:  # malformed, a key given twice, aliases, nesting or an integer beyond bounds
        raise SweepFileError(str(err)) from None
    if not isinstance(data, dict):
        raise SweepFileError(f"{source}: a sweep file is a mapping of {', '.join(_TOP)}")
    unknown = [k for k in data if k not in _TOP]
    if unknown:
        raise _err(source, str(unknown[0]), f"unknown field; valid: {', '.join(_TOP)}")
    compute = data.get("compute")
    if compute not in OVERRIDES:
        raise _err(source, "compute", f"{shown(compute)} is not one of {', '.join(COMPUTES)}")
    kinds = OVERRIDES[compute]
    name = _typed(source, "name", data.get("name", Path(source).stem or "sweep"), str)
    fixed_in = data.get("fixed") or {}
    axes_in = data.get("axes") or {}
    for field, block in (("fixed", fixed_in), ("axes", axes_in)):
        if not isinstance(block, dict):
            raise _err(source, field, "not a mapping of settings")
        for key in block:
            if key not in kinds:
                raise _err(source, f"{field}.{key}", f"unknown override for compute: {compute}; valid: "
                                                     f"{', '.join(kinds)}")
    both = set(fixed_in) & set(axes_in)
    if both:
        key = sorted(both)[0]
        raise _err(source, f"axes.{key}", "also in fixed; valid: one of the two")
    if not axes_in:
        raise _err(source, "axes", "no axis; valid: at least one setting to vary")
    sampling = data.get("sampling", "grid")
    if sampling not in ("grid", "random"):
        raise _err(source, "sampling", f"{shown(sampling)} is not grid or random")
    samples = seed = None
    if sampling == "random":
        if "samples" not in data:
            raise _err(source, "samples", "missing; random sampling needs the number of points")
        samples = _typed(source, "samples", data["samples"], int)
        if not 1 <= samples <= MAX_POINTS:
            raise _err(source, "samples", f"{samples} is out of range; valid: 1 to {MAX_POINTS} "
                                             "(sweeps.spec.MAX_POINTS)")
        seed = _typed(source, "seed", data.get("seed", 0), int)
        if seed < 0:
            raise _err(source, "seed", f"{seed} is out of range; valid: >= 0")
    else:
        for key in ("samples", "seed"):
            if key in data:
                raise _err(source, key, "only for sampling: random")
    batch = data.get("batch_size", "auto")
    batch_size = None
    if batch != "auto":
        batch_size = _typed(source, "batch_size", batch, int)
        if batch_size < 1:
            raise _err(source, "batch_size", f"{batch_size} is out of range; valid: auto or an integer >= 1")
    fixed = dict(DEFAULTS[compute])
    for key, value in fixed_in.items():
        fixed[key] = _checked(source, f"fixed.{key}", _typed(source, f"fixed.{key}", value, kinds[key]), key)
    for key in axes_in:
        fixed.pop(key, None)
    if sampling == "grid":
        _check_grid_size(source, axes_in)
        values = {k: [_checked(source, f"axes.{k}", x, k) for x in _axis_values(source, f"axes.{k}", v, kinds[k])]
                  for k, v in axes_in.items()}
        count = math.prod(len(v) for v in values.values())
        if count > MAX_POINTS:
            raise _err(source, "axes", f"{count} points; valid: at most {MAX_POINTS}")
        grids = np.meshgrid(*[np.arange(len(v)) for v in values.values()], indexing="ij")
        index = np.stack([g.ravel() for g in grids], axis=1)
        names = list(values)
        points = tuple({**fixed, **{k: values[k][i] for k, i in zip(names, row)}} for row in index)
    else:
        rng = np.random.default_rng(seed)
        draws = {k: [_checked(source, f"axes.{k}", x, k) for x in _draw(source, f"axes.{k}", v, kinds[k], rng, samples)]
                 for k, v in axes_in.items()}
        points = tuple({**fixed, **{k: draws[k][i] for k in draws}} for i in range(samples))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _err(source, "description", "not a string")
    figure = data.get("figure")
    if figure is not None and figure not in FIGURES:
        raise _err(source, "figure", f"{shown(figure)} is not one of {', '.join(FIGURES)}")
    if figure is not None:
        kind, needs = FIGURE_NEEDS[figure]
        valid = ", ".join(f for f, (k, _) in FIGURE_NEEDS.items() if k == compute) or "none"
        if kind != compute:
            raise _err(source, "figure", f"{figure} draws {kind} points, not {compute}; valid for compute: "
                                         f"{compute}: {valid}")
        missing = [k for k in needs if any(k not in p for p in points)]
        if missing:
            raise _err(source, "figure", f"{figure} needs the setting {missing[0]} (an axis or fixed)")
    seen, repeat = set(), None
    for p in points:
        pid = point_id(p)
        if pid in seen and repeat is None:
            repeat = p
        seen.add(pid)
    if repeat is not None:
        varied = {k: repeat[k] for k in axes_in}
        n = len(points) - len(seen)
        raise _err(source, "axes", f"{n} point{"s repeat" if n > 1 else " repeats"} another (e.g. {shown(varied)}); valid: "
                                   "distinct points (a repeated list value, a range of equal ends, or random draws "
                                   "from few values)")
    return Sweep(name=name, compute=compute, description=description, fixed=fixed, axes=dict(axes_in),
                 sampling=sampling, samples=samples, seed=seed, batch_size=batch_size, figure=figure, points=points,
                 source=source, text=text)


def with_fixed(sweep: Sweep, **settings) -> Sweep:
    """The sweep with ``settings`` added to (or replacing) its fixed settings, loaded as strictly as a file
    (SweepFileError naming the setting); an axis of that name stays an axis. ``None`` values are left out."""
    data = load_yaml(sweep.text, source=sweep.source)
    fixed = dict(data.get("fixed") or {})
    for key, value in settings.items():
        if value is not None and key not in (data.get("axes") or {}):
            fixed[key] = value
    data["fixed"] = fixed
    return load_sweep_text(yaml.safe_dump(data, sort_keys=False), source=sweep.source)


def shipped_sweeps() -> list[str]:
    """The names of the sweep files shipped in ``sweeps/`` (run by name)."""
    from drake_flexloop.resources import data_dir

    return sorted(p.stem for p in data_dir("sweeps").glob("*.yaml"))


def load_sweep(path) -> Sweep:
    """:func:`load_sweep_text` of the file ``path`` (a path, or the name of a shipped sweep in ``sweeps/``)."""
    from drake_flexloop.resources import data_dir

    p = Path(path)
    if not p.is_file() and p.suffix == "" and (data_dir("sweeps") / f"{p.name}.yaml").exists():
        p = data_dir("sweeps") / f"{p.name}.yaml"
    if not os.path.lexists(p):
        raise SweepFileError(f"{path}: no such sweep file; valid: a path, or a shipped sweep: "
                             f"{', '.join(shipped_sweeps())}")
    try:
        text = read_text(p, what="sweep file", valid="a sweep YAML file")
    except StrictFileError as err:  # not a regular file, larger than the bound, not UTF-8, unreadable
        raise SweepFileError(f"{path}: cannot be read: {err.reason}; valid: {err.valid}") from None
    return load_sweep_text(text, source=str(path))
