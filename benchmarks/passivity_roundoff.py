"""Which figures of ``drake-flexloop passivity --json`` the model fixes, and which round-off fixes.

A code change that evaluates the same equations in another order changes
the round-off of every linearisation, so the acceptance "the passivity
figures unchanged to 1e-10 relative" is only fair for figures that the
model determines to 1e-10. This script measures that, for whichever
``drake_flexloop`` is on the Python path:

1. It runs the ``passivity`` command in this process (``--plant``, ``--mu``,
   ``--C1`` as given, ``--json``) unperturbed: the base figures (the same
   bits as the command run on its own).
2. It runs it again ``--seeds`` times with every linearisation the command
   takes (each ``Linearize`` of Drake that a ``drake_flexloop`` module calls:
   the analysis diagram tau_hat -> rho_mu_dot, the plant, the controller and
   measurement chains, the whole closed loop) perturbed at round-off level:
   each entry ``X_ij`` of A, B, C, D becomes ``X_ij + e r_ij X_ij`` with
   ``r_ij`` uniform in [-1, 1] (seeded) and ``e = --ulps * 2**-52`` (one ulp
   by default). Zero entries stay zero: the model's structure is kept, only
   its last bits move.
3. For every numeric leaf of the JSON (machine timings left out) it prints
   the base value and the spread: ``max_seed |v - v0| / max(|v|, |v0|)``.
   With ``--compare OTHER.json`` (the same command's JSON from another code
   version) it prints the base-vs-other difference too and says, per leaf,
   whether the round-off spread covers it ("round-off": not determined to
   the tolerance by the model, so a difference of that size is no change of
   behaviour) or not ("CHANGED").
4. The near-pole sensitivity of ``tests.frequency_sweep.min_eig``: from the
   unperturbed A of the analysis diagram, the pole nearest the sweep's
   minimum frequency, its condition number ``kappa = ||y|| ||x|| / |y^H x|``
   (left and right eigenvectors), its round-off uncertainty
   ``kappa eps ||A||_2`` (and the componentwise ``eps |y|^T |A| |x| / |y^H x|``,
   the bound for this script's perturbation), the distance from the
   evaluation point j w_min to the pole, and their ratio: to first order the
   relative uncertainty of a value that varies as 1 / (jw - lambda) there.
   The pole's measured spread over the seeds is printed beside it.

5. With ``--perturb operating-point`` the linearisations are left alone and
   each joint angle of the rigid inverse kinematics that the operating
   points are built from moves by ``--ulps`` ulps instead (seeded): the
   round-off upstream of the truth mass matrix's conditioning (cond M about
   1e8), which a perturbation of Linearize's output does not see.

Run (from the repository root; 2 plants x 11 runs take a few minutes)::

    python benchmarks/passivity_roundoff.py --plant truth --mu 0.8 --seeds 10
    python benchmarks/passivity_roundoff.py --plant design --mu 0.8 --seeds 10 --ulps 4 \\
        --compare other_tree_design.json --out build/bench/passivity_roundoff_design.json

``--save-linearisations FILE.npz`` keeps the base run's unperturbed matrices
and ``--compare-linearisations FILE.npz`` prints, per linearisation, by how
many ulps its entries differ from those saved by another code version: the
size of the round-off change that version made, to set ``--ulps`` by.

``--all`` prints every leaf (default: those with a nonzero spread or a
difference beyond ``--tol``, 1e-10).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import time

import numpy as np
import scipy.linalg

EPS = 2.0**-52
TINY = 1e-300


# ---------------------------------------------------------------------------
# The perturbed linearisation
# ---------------------------------------------------------------------------


class _PerturbedLinearSystem:
    """What the package reads of Drake's ``Linearize`` result (A, B, C, D), perturbed; anything else delegated."""

    def __init__(self, lin, rng, e, scale="entry"):
        self._lin = lin
        self._m = {}
        for name in "ABCD":
            X = np.array(getattr(lin, name)(), dtype=float, copy=True)
            if e > 0.0 and X.size:
                r = rng.uniform(-1.0, 1.0, X.shape)
                if scale == "row":  # an ulp of the row's largest entry, on the nonzero entries
                    S = np.where(X != 0.0, np.max(np.abs(X), axis=1, keepdims=True), 0.0)
                    X = X + (e * r) * S
                else:
                    X = X + (e * r) * X
            self._m[name] = X

    def A(self):
        return self._m["A"].copy()

    def B(self):
        return self._m["B"].copy()

    def C(self):
        return self._m["C"].copy()

    def D(self):
        return self._m["D"].copy()

    def __getattr__(self, name):
        return getattr(self._lin, name)


class Perturbation:
    """Replaces ``Linearize`` in every loaded ``drake_flexloop`` module by a perturbing wrapper.

    ``set(seed, e)`` arms it (``e = 0``: pass-through, the unperturbed bits);
    ``analysis`` keeps the last (perturbed) A of the diagram whose output is
    ``rho_mu_dot`` (the tau_hat -> rho_mu_dot analysis diagram).
    """

    ANALYSIS_OUTPUT = "rho_mu_dot"

    def __init__(self):
        from pydrake.systems.primitives import Linearize

        self._orig = Linearize
        self.rng = np.random.default_rng(0)
        self.e = 0.0
        self.scale = "entry"
        self.analysis_A = None
        self.n_calls = 0
        self.record = None  # a list: each call's unperturbed (name of its output port, A, B, C, D)

        def wrapper(system, context, *args, **kwargs):
            lin = self._orig(system, context, *args, **kwargs)
            self.n_calls += 1
            out = _PerturbedLinearSystem(lin, self.rng, self.e, self.scale) if self.e > 0.0 else lin
            try:
                port = kwargs.get("output_port_index", args[1] if len(args) > 1 else None)
                port_name = system.get_output_port(port).get_name() if port is not None else "(none)"
            except Exception:  # noqa: BLE001 - a port selection (not an index): not the analysis diagram
                port_name = "(selection)"
            if port_name == self.ANALYSIS_OUTPUT:
                self.analysis_A = np.array(out.A(), dtype=float)
            if self.record is not None:
                self.record.append((port_name,) + tuple(np.array(getattr(lin, n)(), dtype=float) for n in "ABCD"))
            return out

        self.wrapper = wrapper

    def install(self):
        """Put the wrapper in pydrake.systems.primitives (before the package imports it) and in any module that
        already holds the original."""
        import pydrake.systems.primitives as primitives

        primitives.Linearize = self.wrapper
        for name, mod in list(sys.modules.items()):
            if name.startswith("drake_flexloop") and getattr(mod, "Linearize", None) is self._orig:
                mod.Linearize = self.wrapper

    def patched_modules(self) -> list:
        """The drake_flexloop modules whose ``Linearize`` is the wrapper (after a run has imported them)."""
        return sorted(n for n, m in list(sys.modules.items())
                      if n.startswith("drake_flexloop") and getattr(m, "Linearize", None) is self.wrapper)

    def set(self, seed: int, e: float, scale: str = "entry"):
        self.rng = np.random.default_rng(seed)
        self.e = float(e)
        self.scale = scale
        self.analysis_A = None
        self.n_calls = 0
        self.record = None


class OperatingPointPerturbation:
    """Replaces ``model.kinematics.rigid_inverse_kinematics`` in every ``drake_flexloop`` module by a wrapper
    that moves each joint angle it returns by ``e r |theta_i|`` (r uniform in [-1, 1], seeded): the operating
    point of every linearisation (the pose's inverse kinematics, the static deflections and modes built on it)
    moved by round-off, upstream of the mass matrix's conditioning that a perturbation of Linearize's output
    does not see. ``set(seed, e)`` arms it (``e = 0``: pass-through)."""

    def __init__(self):
        import drake_flexloop.model.kinematics as kinematics

        self._orig = kinematics.rigid_inverse_kinematics
        self.rng = np.random.default_rng(0)
        self.e = 0.0

        def wrapper(*args, **kwargs):
            theta = self._orig(*args, **kwargs)
            if self.e == 0.0:
                return theta
            t = np.array(theta, dtype=float)
            return t + self.e * self.rng.uniform(-1.0, 1.0, t.shape) * np.abs(t)

        self.wrapper = wrapper

    def install(self):
        """Put the wrapper in every loaded drake_flexloop module that holds the original."""
        for name, mod in list(sys.modules.items()):
            if name.startswith("drake_flexloop") and getattr(mod, "rigid_inverse_kinematics", None) is self._orig:
                mod.rigid_inverse_kinematics = self.wrapper

    def set(self, seed: int, e: float, scale: str = "entry"):
        self.rng = np.random.default_rng(seed)
        self.e = float(e)


def _save_linearisations(path, record):
    arrays = {}
    for i, (port, *mats) in enumerate(record):
        arrays[f"{i}_port"] = np.array(port)
        for n, X in zip("ABCD", mats):
            arrays[f"{i}_{n}"] = X
    np.savez(path, **arrays)


def _compare_linearisations(path, record):
    """Per linearisation of the base run: the largest entrywise difference from another version's, in units of
    ``eps |X_ij|`` (ulps of the entry), and the relative norm of the difference."""
    other = np.load(path)
    lines = []
    for i, (port, *mats) in enumerate(record):
        if f"{i}_A" not in other:
            lines.append(f"  #{i} ({port}): not in {path}")
            continue
        parts = []
        for n, X in zip("ABCD", mats):
            Y = other[f"{i}_{n}"]
            if X.shape != Y.shape:
                parts.append(f"{n} shape {X.shape} vs {Y.shape}")
                continue
            if not X.size:
                continue
            d = np.abs(X - Y)
            big = np.maximum(np.abs(X), np.abs(Y))
            nz = big > 0
            ulps = float(np.max(d[nz] / (EPS * big[nz]))) if nz.any() else 0.0
            nrm = float(np.linalg.norm(d) / max(np.linalg.norm(X), TINY))
            parts.append(f"{n}: max {ulps:.3g} ulp, ||dX||/||X|| {nrm:.2e}, {int(np.count_nonzero(d))}/{X.size} differ")
        lines.append(f"  #{i} ({port}, {mats[0].shape[0]} states): " + "; ".join(parts))
    return lines


# ---------------------------------------------------------------------------
# The command and its leaves
# ---------------------------------------------------------------------------


def run_passivity(argv) -> dict:
    """``passivity ... --json`` of the package's CLI, in this process; its JSON."""
    from drake_flexloop.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(list(argv))
    if rc != 0:
        raise RuntimeError(f"passivity {' '.join(argv)} exited with {rc}")
    return json.loads(buf.getvalue())


def _machine_timing(key: str) -> bool:
    return key == "timing_s" or (key.endswith("time_s") and key not in ("sim_time_s", "time_step_s"))


def leaves(d, path="") -> dict:
    """Numeric leaves (bools excluded) by dotted path; machine timings left out."""
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            if not _machine_timing(k):
                out.update(leaves(v, f"{path}{k}."))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.update(leaves(v, f"{path}[{i}]."))
    elif isinstance(d, (int, float)) and not isinstance(d, bool):
        out[path.rstrip(".")] = float(d)
    return out


def others(d, path="") -> dict:
    """Non-numeric leaves (strings, bools, nulls) by dotted path."""
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            if not _machine_timing(k):
                out.update(others(v, f"{path}{k}."))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.update(others(v, f"{path}[{i}]."))
    elif not (isinstance(d, (int, float)) and not isinstance(d, bool)):
        out[path.rstrip(".")] = d
    return out


def rel(a: float, b: float) -> float:
    if a == b:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / max(abs(a), abs(b), TINY)


# ---------------------------------------------------------------------------
# Near-pole sensitivity
# ---------------------------------------------------------------------------


def pole_sensitivity(A: np.ndarray, f_hz: float) -> dict:
    """The eigenvalue of A nearest j 2 pi f_hz (upper half plane), its condition and round-off uncertainty."""
    lam, yl, xr = scipy.linalg.eig(A, left=True, right=True)
    s = 2j * np.pi * f_hz
    k = int(np.argmin(np.abs(lam - s) + np.where(lam.imag >= 0, 0.0, np.inf)))
    x, y = xr[:, k], yl[:, k]
    yx = abs(np.vdot(y, x))
    kappa = np.linalg.norm(x) * np.linalg.norm(y) / yx
    normA = np.linalg.norm(A, 2)
    d_norm = kappa * EPS * normA
    d_comp = EPS * float(np.abs(y) @ np.abs(A) @ np.abs(x)) / yx
    # RMS of the first-order shift y^H dA x / y^H x for dA_ij = EPS r_ij A_ij, r uniform in [-1, 1]
    d_rms = EPS * math.sqrt(float(np.sum((np.abs(y)[:, None] ** 2) * A**2 * (np.abs(x)[None, :] ** 2))) / 3.0) / yx
    dist = abs(s - lam[k])
    return {
        "pole": [float(lam[k].real), float(lam[k].imag)],
        "pole_hz": float(abs(lam[k]) / (2 * np.pi)),
        "evaluation_hz": float(f_hz),
        "distance_rad_s": float(dist),
        "distance_hz": float(dist / (2 * np.pi)),
        "kappa": float(kappa),
        "norm_A": float(normA),
        "n_states": int(A.shape[0]),
        "pole_uncertainty_normwise": float(d_norm),
        "pole_uncertainty_componentwise": float(d_comp),
        "pole_uncertainty_rms_1ulp": float(d_rms),
        "relative_sensitivity_normwise": float(d_norm / dist),
        "relative_sensitivity_componentwise": float(d_comp / dist),
    }


def nearest_pole(A: np.ndarray, f_hz: float) -> complex:
    lam = np.linalg.eigvals(A)
    s = 2j * np.pi * f_hz
    return complex(lam[int(np.argmin(np.abs(lam - s) + np.where(lam.imag >= 0, 0.0, np.inf)))])


# ---------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="truth", choices=["truth", "design"])
    ap.add_argument("--mu", type=float, default=0.8)
    ap.add_argument("--C1", type=float, default=None)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--ulps", type=float, default=1.0, help="e = ulps * 2**-52 (default 1)")
    ap.add_argument("--scale", default="entry", choices=["entry", "row"],
                    help="entry: X_ij + e r X_ij (default); row: X_ij + e r max_k |X_ik| on the nonzero entries")
    ap.add_argument("--perturb", default="linearisation", choices=["linearisation", "operating-point"],
                    help="linearisation: every entry of each Linearize's A, B, C, D (default); operating-point: "
                         "each joint angle of the rigid inverse kinematics the operating points are built from")
    ap.add_argument("--compare", default=None, help="the same command's JSON from another code version")
    ap.add_argument("--tol", type=float, default=1e-10, help="the acceptance tolerance (relative)")
    ap.add_argument("--all", action="store_true", help="print every numeric leaf")
    ap.add_argument("--out", default=None, help="write the measurements as JSON here")
    ap.add_argument("--base-json", default=None, metavar="FILE.json",
                    help="write the base (unperturbed) run's JSON here: the command's own output")
    ap.add_argument("--save-linearisations", default=None, metavar="FILE.npz",
                    help="save the base run's unperturbed A, B, C, D of every Linearize, in call order")
    ap.add_argument("--compare-linearisations", default=None, metavar="FILE.npz",
                    help="print how many ulps each entry differs from another version's saved linearisations")
    args = ap.parse_args(argv)

    cli = ["passivity", "--plant", args.plant, "--mu", repr(args.mu), "--json"]
    if args.C1 is not None:
        cli += ["--C1", repr(args.C1)]
    e = args.ulps * EPS
    pert = Perturbation()
    pert.install()
    import drake_flexloop

    op = None
    if args.perturb == "operating-point":
        import drake_flexloop.model.kinematics  # noqa: F401 - the original, before the modules that import it
        op = OperatingPointPerturbation()
    t0 = time.perf_counter()
    pert.set(0, 0.0)
    pert.record = []
    base = run_passivity(cli)
    record, pert.record = pert.record, None
    if args.base_json:
        with open(args.base_json, "w") as fh:
            json.dump(base, fh, indent=2)
    if args.save_linearisations:
        _save_linearisations(args.save_linearisations, record)
    A0 = pert.analysis_A
    n_lin = pert.n_calls
    patched = pert.patched_modules()
    print(f"base run: {time.perf_counter() - t0:.1f} s, {n_lin} linearisations; drake_flexloop from "
          f"{drake_flexloop.__path__[0]}, Linearize wrapped in {', '.join(patched)}", file=sys.stderr)
    if n_lin == 0:
        raise RuntimeError("the command took no linearisation through Linearize: nothing to perturb")
    L0, S0 = leaves(base), others(base)
    runs, poles, changed_other, structural = [], [], {}, {}
    f_min = L0.get("tests.frequency_sweep.min_frequency_hz")
    if op is not None:
        op.install()  # every module the base run imported
    for seed in range(1, args.seeds + 1):
        t1 = time.perf_counter()
        (op if op is not None else pert).set(seed, e, args.scale)
        r = run_passivity(cli)
        Li, Si = leaves(r), others(r)
        if set(Li) != set(L0):  # e.g. the minimal realisation kept another number of states: a structural change
            structural[seed] = sorted(set(Li) ^ set(L0))
        runs.append(Li)
        for k, v in Si.items():
            if k != "model" and v != S0.get(k):
                changed_other.setdefault(k, set()).add(json.dumps(v))
        if pert.analysis_A is not None and f_min is not None:
            poles.append(nearest_pole(pert.analysis_A, f_min))
        print(f"seed {seed}: {time.perf_counter() - t1:.1f} s", file=sys.stderr)

    if args.compare_linearisations:
        print(f"\nthe base run's linearisations against {args.compare_linearisations}:")
        print("\n".join(_compare_linearisations(args.compare_linearisations, record)))
    other = leaves(json.load(open(args.compare))) if args.compare else None
    rows = []
    for k, v0 in L0.items():
        vals = [ri[k] for ri in runs if k in ri]
        spread = max((rel(v, v0) for v in vals), default=0.0) if len(vals) == len(runs) else math.inf
        diff = rel(v0, other[k]) if other is not None and k in other else None
        rows.append({"key": k, "base": v0, "spread": spread, "min": min(vals + [v0]), "max": max(vals + [v0]),
                     "other": None if diff is None else other[k], "diff": diff,
                     "covered": None if diff is None else bool(diff <= max(spread, args.tol))})

    print(f"\npassivity --plant {args.plant} --mu {args.mu:g}: {len(L0)} numeric leaves, {args.seeds} seeds at "
          f"{args.ulps:g} ulp (e = {e:.3g}) of each "
          f"{'joint angle of the operating point' if op is not None else ('entry' if args.scale == 'entry' else 'row maximum')}")
    hdr = "| key | base | spread (max rel) | range |"
    if other is not None:
        hdr += " other | base vs other | verdict |"
    print(hdr)
    print("|" + "---|" * (hdr.count("|") - 1))
    for row in rows:
        show = args.all or row["spread"] > args.tol or (row["diff"] is not None and row["diff"] > args.tol)
        if not show:
            continue
        line = f"| {row['key']} | {row['base']!r} | {row['spread']:.2e} | [{row['min']:.10g}, {row['max']:.10g}] |"
        if other is not None:
            if row["diff"] is None:
                line += " - | - | - |"
            else:
                verdict = "within tol" if row["diff"] <= args.tol else ("round-off" if row["covered"] else "CHANGED")
                line += f" {row['other']!r} | {row['diff']:.2e} | {verdict} |"
        print(line)
    n_det = sum(1 for r in rows if r["spread"] <= args.tol)
    print(f"\n{n_det} of {len(rows)} leaves within {args.tol:g} under the perturbation; "
          f"{len(rows) - n_det} spread beyond it.")
    if other is not None:
        beyond = [r for r in rows if r["diff"] is not None and r["diff"] > args.tol]
        uncovered = [r for r in beyond if not r["covered"]]
        print(f"{len(beyond)} leaves differ from --compare beyond {args.tol:g}; {len(uncovered)} of them by more "
              f"than their round-off spread" + (": " + ", ".join(r["key"] for r in uncovered) if uncovered else "."))
    if structural:
        print(f"the JSON's numeric keys changed under the perturbation in {len(structural)} of {len(runs)} seeds "
              f"(spread inf for the keys that went): " + "; ".join(f"seed {k}: {', '.join(v[:4])}"
                                                                + (" ..." if len(v) > 4 else "")
                                                                for k, v in structural.items()))
    if changed_other:
        print("non-numeric leaves that changed under the perturbation:")
        for k, vs in changed_other.items():
            print(f"  {k}: base {json.dumps(S0.get(k))}, perturbed {sorted(vs)}")
    else:
        print("every verdict, status, bool and string unchanged under the perturbation.")

    sens = None
    if A0 is not None and f_min is not None:
        sens = pole_sensitivity(A0, f_min)
        me = L0.get("tests.frequency_sweep.min_eig")
        me_spread = next((r["spread"] for r in rows if r["key"] == "tests.frequency_sweep.min_eig"), None)
        print(f"\nnear-pole sensitivity of tests.frequency_sweep.min_eig = {me!r} at {f_min!r} Hz "
              f"(analysis diagram, {sens['n_states']} states):")
        print(f"  nearest pole {sens['pole'][0]:.6e} + {sens['pole'][1]:.12f} j rad/s ({sens['pole_hz']:.12f} Hz); "
              f"distance of j w_min from it {sens['distance_rad_s']:.4e} rad/s ({sens['distance_hz']:.4e} Hz)")
        print(f"  kappa = {sens['kappa']:.4e}, ||A||_2 = {sens['norm_A']:.4e}: pole uncertainty "
              f"kappa eps ||A|| = {sens['pole_uncertainty_normwise']:.3e} rad/s, componentwise "
              f"{sens['pole_uncertainty_componentwise']:.3e}, RMS at 1 ulp {sens['pole_uncertainty_rms_1ulp']:.3e}")
        print(f"  uncertainty / distance = {sens['relative_sensitivity_normwise']:.3e} (normwise), "
              f"{sens['relative_sensitivity_componentwise']:.3e} (componentwise): the first-order relative "
              f"uncertainty of a value ~ 1 / (jw - lambda) there")
        if poles:
            p = np.array(poles)
            p0 = nearest_pole(A0, f_min)
            print(f"  measured over {len(p)} seeds at {args.ulps:g} ulp: pole real part in "
                  f"[{p.real.min():.3e}, {p.real.max():.3e}] (base {p0.real:.3e}), imaginary part spread "
                  f"{np.max(np.abs(p.imag - p0.imag)):.3e} rad/s, |shift| max {np.max(np.abs(p - p0)):.3e} rad/s; "
                  f"max |shift| / distance {np.max(np.abs(p - p0)) / sens['distance_rad_s']:.3e}; "
                  f"min_eig spread {me_spread:.3e}")
            sens["measured_pole_shift_max"] = float(np.max(np.abs(p - p0)))
            sens["measured_pole_real"] = [float(p.real.min()), float(p.real.max())]

    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"argv": cli, "seeds": args.seeds, "ulps": args.ulps, "scale": args.scale, "e": e, "linearisations": n_lin,
                       "patched_modules": patched, "rows": rows, "pole_sensitivity": sens,
                       "changed_non_numeric": {k: sorted(v) for k, v in changed_other.items()},
                       "structural_changes": structural}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
