"""The exit-code contract of ``drake-flexloop`` on bad inputs and faults, one case each.

Every case runs the real CLI (:func:`drake_flexloop.cli.main` in-process, or
``python -m drake_flexloop.cli`` in a fresh process where the case needs one)
in a work folder of its own that holds the inputs (:func:`make_inputs`) and is
the working directory, so that default output folders land inside it too. A
case asserts the exit status, that stderr is ONE line naming the flag or
field and its value, that no traceback is printed, that stdout is empty, and
that the work folder is exactly as before (nothing written, half-written or
left in a temporary folder, inside ``--out`` or outside it).

``tests/cli/bad_inputs_table.py`` prints the cases as a Markdown table
(command, exit status, first line of stderr).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from drake_flexloop.cli import main

REPO_ROOT = Path(__file__).resolve().parents[2]
TESTBED = REPO_ROOT / "models" / "testbed.yaml"
RIG = REPO_ROOT / "models" / "rig.yaml"
C050 = (REPO_ROOT / "diagrams" / "x_translation_c050.yaml").read_text(encoding="utf-8")
PULSE = (REPO_ROOT / "diagrams" / "s1_torque_pulse.yaml").read_text(encoding="utf-8")
#: A place where nothing can be written, whoever runs the tests (root too): sysfs refuses new entries.
UNWRITABLE = "/sys/drake_flexloop_test_out"
#: A file that exists and cannot be read (EIO), for root too.
UNREADABLE = "/proc/self/mem"


def _replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


def _line_scenario(*edits: tuple[str, str]) -> str:
    """x_translation_c050.yaml with its model path absolute and ``edits`` (old, new) applied."""
    text = _replace(C050, "model: ../models/rig.yaml", f"model: {RIG}")
    for old, new in edits:
        text = _replace(text, old, new)
    return text


def _pulse_scenario(*edits: tuple[str, str]) -> str:
    text = _replace(PULSE, "model: ../models/testbed.yaml", f"model: {TESTBED}")
    for old, new in edits:
        text = _replace(text, old, new)
    return text


def _model(*edits: tuple[str, str]) -> str:
    text = TESTBED.read_text(encoding="utf-8")
    for old, new in edits:
        text = _replace(text, old, new)
    return text


def make_inputs(w: Path) -> None:
    """The input files and folders the cases name, in the work folder ``w``."""
    files = {
        # model files
        "binary.yaml": b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe binary",
        "empty.yaml": b"",
        "nonsense_basis.yaml": _model(("basis: clamped_free", "basis: nonsense")),
        "refpose.yaml": _model(("reference_pose: [-0.3, 0.8, 0.0]", "reference_pose: [-0.3, 2.0, 0.0]")),
        "neg_ei.yaml": _model(("EI: 39.3", "EI: -39.3")),
        "string_ei.yaml": _model(("EI: 39.3", 'EI: "stiff"')),
        "nan_ei.yaml": _model(("EI: 39.3", "EI: .nan")),
        "unknown_key_model.yaml": _model(("reference_pose:", "colour: blue\nreference_pose:")),
        "malformed.yaml": "name: [unclosed\n  controller: {C1: 0.5\n",
        # scenario files
        "sc_escape.yaml": _line_scenario(("name: x_translation_c050", 'name: "../../escape"')),
        "sc_noname.yaml": _line_scenario(("name: x_translation_c050", 'name: ""')),
        "sc_hidden.yaml": _line_scenario(("name: x_translation_c050", "name: .hidden")),
        "sc_unknown_key.yaml": _line_scenario(("seed: 1", "seed: 1\nspeed: 3")),
        "sc_negative_duration.yaml": _line_scenario(("duration: 4.0", "duration: -1.0")),
        "sc_string_duration.yaml": _line_scenario(("duration: 4.0", 'duration: "long"')),
        "sc_nan_duration.yaml": _line_scenario(("duration: 4.0", "duration: .nan")),
        "sc_huge_duration.yaml": _line_scenario(("duration: 4.0", "duration: 1.0e+9"),
                                                ("sample_times: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]", "")),
        "sc_yaml_exponent.yaml": _line_scenario(("duration: 4.0", "duration: 1e9"),
                                                ("sample_times: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]", "")),
        "sc_tiny_step.yaml": _line_scenario(("max_step_size: 1.0e-3", "max_step_size: 1.0e-9")),
        "sc_string_seed.yaml": _line_scenario(("seed: 1", "seed: one")),
        "sc_float_modes.yaml": _line_scenario(("modes_per_link: 2 ", "modes_per_link: 2.5 ")),
        "sc_model_missing.yaml": _line_scenario((f"model: {RIG}", "model: no_such_rig.yaml")),
        "sc_model_dir.yaml": _line_scenario((f"model: {RIG}", "model: modeldir")),
        "sc_model_bad_basis.yaml": _line_scenario((f"model: {RIG}", "model: nonsense_basis.yaml"),
                                                  ("basis: legendre", "basis: null")),
        "sc_bad_basis.yaml": _line_scenario(("basis: legendre", "basis: nonsense")),
        "sc_zeta.yaml": _line_scenario(("zeta: 1.0", "zeta: 0.4")),
        "sc_C1.yaml": _line_scenario(("C1: 0.5", "C1: 1.2")),
        "sc_unreachable_end.yaml": _line_scenario(("end: [0.0, 0.8, 0.0]", "end: [1.5, 0.8, 0.0]")),
        "sc_sample_times.yaml": _line_scenario(("sample_times: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]",
                                                "sample_times: [0.5, 9.0]")),
        "sc_log_period.yaml": _line_scenario(("log_period: 0.005", "log_period: 10.0")),
        "sc_wrong_scheme.yaml": _line_scenario(("scheme: runge_kutta3", "scheme: leapfrog")),
        "sc_estimator_kalman.yaml": _line_scenario(("sensors: sampled", "sensors: ideal\nestimator: kalman")),
        "sc_exact_sampled.yaml": _line_scenario(("sensors: sampled", "sensors: sampled\nestimator: exact")),
        "sc_list.yaml": "- 1\n- 2\n",
        "sc_stepper_negative.yaml": _line_scenario(("plant_stepper: {time_step: 1.0e-3, accuracy: 1.0e-2}",
                                                    "plant_stepper: {time_step: -1.0e-3, accuracy: 1.0e-3}")),
        "sc_stepper_accuracy.yaml": _line_scenario(("plant_stepper: {time_step: 1.0e-3, accuracy: 1.0e-2}",
                                                    "plant_stepper: {time_step: 1.0e-3, accuracy: 0.5}")),
        "sc_stepper_period.yaml": _line_scenario(("plant: design", "plant: truth"),
                                                 ("plant_stepper: {time_step: 1.0e-3, accuracy: 1.0e-2}",
                                                  "plant_stepper: {time_step: 2.0e-3, accuracy: 1.0e-3}")),
        "sc_pulse_off_grid.yaml": _pulse_scenario(("t_off: 0.5", "t_off: 0.5012")),
        "sc_pulse_joint.yaml": _pulse_scenario(("joint: 1", "joint: 7")),
        "sc_unreachable_start.yaml": _pulse_scenario(("initial_pose: [-0.3, 0.8, 0.0]",
                                                      "initial_pose: [-0.3, 2.5, 0.0]")),
        # a run the divergence guard must stop at once (exit 1)
        "sc_guard.yaml": _line_scenario(("seed: 1", "seed: 1\nguard: {max_tip_deflection_fraction: 1.0e-12}")),
        # explicit Euler with a fixed 10 ms step on the truth plant's elastic modes: the state blows up
        "sc_euler.yaml": _pulse_scenario(
            ("integrator: {scheme: runge_kutta3, accuracy: 1.0e-4, max_step_size: 0.01}",
             "integrator: {scheme: explicit_euler, accuracy: 1.0e-4, max_step_size: 0.01, use_error_control: false}"),
            ("plant_stepper: {time_step: 0.005, accuracy: 5.0e-5}", "plant_stepper: {time_step: 0.0}"),
        ),
        # strict files: duplicate keys, hostile YAML, family 11's messages
        "dup_ei.yaml": _model(("EI: 39.3", "EI: 39.3\n      EI: 19.65")),
        "dup_top_model.yaml": _model(("elbows:", "elbows:\n  arm1: outward\nelbows:")),
        "sc_dup_mu.yaml": _line_scenario(("  mu: 0.8", "  mu: 0.8\n  mu: 0.3")),
        "sweep_dup_axis.yaml": "name: dup\ncompute: passivity\naxes:\n  mu: [0.5, 0.6, 0.7, 0.8]\n"
                               "  C1: [0.3, 0.5]\n  mu: [0.5]\n",
        "alias_bomb.yaml": _alias_bomb(),
        "sweep_alias_bomb.yaml": "name: bomb\ncompute: passivity\n" + _alias_bomb(),
        "sweep_deep.yaml": "name: deep\ncompute: passivity\naxes:\n  mu: " + "[" * 10_000 + "\n",
        "sc_huge_int.yaml": _line_scenario(("seed: 1", "seed: " + "7" * 400)),
        "int_key_model.yaml": _model(("elbows:", "7: seven\nelbows:")),
        "latin1_model.yaml": _model(("# The two-arm", "# caf\xe9 rig\n# The two-arm")).encode("latin-1"),
        "extends_list.yaml": "extends: a_list.yaml\n",
        "a_list.yaml": "- 1\n- 2\n",
        "extends_fifo.yaml": "extends: model_fifo\n",
        "short_link.yaml": _model(("length: 0.406 ", "length: 1.0e-6 ")),
        # bounded work
        "sweep_huge_grid.yaml": "name: huge\ncompute: passivity\naxes:\n  mu: {start: 0.0, stop: 1.0, num: 10000}\n"
                                "  C1: {start: 0.1, stop: 0.9, num: 1000}\n",
        "sweep_huge_random.yaml": "name: huge\ncompute: passivity\nsampling: random\nsamples: 10000000\n"
                                  "axes:\n  mu: {uniform: [0.1, 0.9]}\n",
        "sc_tiny_log_period.yaml": _line_scenario(("log_period: 0.005", "log_period: 1.0e-7")),
        # other files
        "afile": "not a folder\n",
        "foreign/notes.txt": "my notes\n",
    }
    for name, content in files.items():
        path = w / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    for folder in ("modeldir", "scenariodir", "adir"):
        (w / folder).mkdir()
    for fifo in ("model_fifo", "scenario_fifo.yaml", "sweep_fifo.yaml"):  # a reader of these would wait for ever
        os.mkfifo(w / fifo)
    for a, b in (("loop_a.yaml", "loop_b.yaml"), ("loop_b.yaml", "loop_a.yaml")):  # a symbolic link loop
        os.symlink(b, w / a)
    with open(w / "sc_2mb.yaml", "wb") as f:  # a scenario beyond the size bound (sparse: nothing is written)
        f.truncate(2_000_000)


def _alias_bomb(levels: int = 9, width: int = 10) -> str:
    """YAML of nested aliases ("billion laughs"): ``width ** levels`` nodes in a file of a few hundred bytes."""
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Case:
    """One bad input or fault: the arguments (``{w}`` is the work folder), the exit status, what stderr names."""

    id: str
    argv: tuple[str, ...]
    status: int
    needles: tuple[str, ...]
    fresh_process: bool = False  # run as ``python -m drake_flexloop.cli`` (needs its own process)
    stdout: bool = False  # the case prints on stdout too (the help of a bare ``drake-flexloop``)

    def args(self, w: Path) -> list[str]:
        return [a.replace("{w}", str(w)) for a in self.argv]

    def command(self) -> str:
        """The command line as a user would type it in the work folder."""
        return " ".join(["drake-flexloop", *(a.replace("{w}/", "").replace("{w}", ".") for a in self.argv)])


def C(id, argv, status, *needles, **kw) -> Case:
    return Case(id, tuple(argv.split()) if isinstance(argv, str) else tuple(argv), status, needles, **kw)


X = "x_translation_c050"
SIM = f"simulate {X} --no-figures --duration 0.05 --out {{w}}/out"

CASES = [
    # --- number flags: NaN, inf, out of range -------------------------------------------------
    C("modes-rho-nan", "modes --json --rho nan 0.8 0", 2, "--rho", "nan", "finite"),
    C("modes-rho-inf", "modes --json --rho -0.3 inf 0", 2, "--rho", "inf", "finite"),
    C("modes-rho-text", "modes --json --rho -0.3 high 0", 2, "--rho", "high"),
    C("modes-rho-two-numbers", "modes --json --rho 0.1 0.2", 2, "--rho", "3 arguments"),
    C("passivity-rho-nan", "passivity --json --rho 0 nan 0", 2, "--rho", "nan"),
    C("passivity-mu-inf", "passivity --json --mu inf", 2, "--mu", "inf", "[0, 1]"),
    C("passivity-mu-nan", "passivity --json --mu nan", 2, "--mu", "nan", "[0, 1]"),
    C("passivity-mu-range", "passivity --json --mu 1.5", 2, "--mu", "1.5", "[0, 1]"),
    C("passivity-C1-nan", "passivity --json --C1 nan", 2, "--C1", "nan", "(0, 1)"),
    C("passivity-C1-one", "passivity --json --C1 1", 2, "--C1", "1", "(0, 1)"),
    C("passivity-zeta-nan", "passivity --json --zeta-s nan", 2, "--zeta-s", "nan", "[0, inf)"),
    C("passivity-zeta-negative", "passivity --json --zeta-s -0.01", 2, "--zeta-s", "-0.01"),
    C("simulate-mu-inf", f"{SIM} --mu inf", 2, "--mu", "inf", "[0, 1]"),
    C("simulate-C1-nan", f"{SIM} --C1 nan", 2, "--C1", "nan"),
    C("simulate-C1-range", f"{SIM} --C1 1.5", 2, "--C1", "1.5", "(0, 1)"),
    C("simulate-duration-nan", f"simulate {X} --duration nan --out {{w}}/out", 2, "--duration", "nan"),
    C("simulate-duration-inf", f"simulate {X} --duration inf --out {{w}}/out", 2, "--duration", "inf"),
    C("simulate-duration-negative", f"simulate {X} --duration -1 --out {{w}}/out", 2, "--duration", "-1"),
    C("simulate-duration-zero", f"simulate {X} --duration 0 --out {{w}}/out", 2, "--duration", "0", "(0, inf)"),
    C("simulate-duration-huge", f"simulate {X} --duration 1e9 --out {{w}}/out", 2, "duration", "1e+09", "steps"),
    C("simulate-modes-negative", f"{SIM} --modes-per-link -1", 2, "--modes-per-link", "-1"),
    C("simulate-modes-fraction", f"{SIM} --modes-per-link 2.5", 2, "--modes-per-link", "2.5"),
    C("simulate-modes-above-limit", f"{SIM} --modes-per-link 201", 2, "--modes-per-link", "201", "200"),
    C("modes-N-1000", "modes --modes-per-link 1000", 2, "--modes-per-link", "1000", "limit of 200", "N^3"),
    C("modes-N-zero", "modes --json --modes-per-link 0", 2, "--modes-per-link", "0"),
    C("passivity-N-500", "passivity --modes-per-link 500", 2, "--modes-per-link", "500", "200"),
    C("modes-sweep-points-one", "modes --sweep-points 1", 2, "--sweep-points", "1"),
    C("modes-sweep-points-nan", "modes --sweep-points nan", 2, "--sweep-points", "nan"),
    C("animate-fps-1e5", f"animate {X} --fps 1e5", 2, "--fps", "1e5", "240"),
    C("animate-fps-zero", f"animate {X} --fps 0", 2, "--fps", "0"),
    C("animate-fps-nan", f"animate {X} --fps nan", 2, "--fps", "nan"),
    C("animate-exaggerate-inf", f"animate {X} --exaggerate inf", 2, "--exaggerate", "inf"),
    C("animate-exaggerate-negative", f"animate {X} --exaggerate -1", 2, "--exaggerate", "-1"),
    C("compare-duration-nan", f"compare {X} --duration nan", 2, "--duration", "nan"),
    C("convergence-table-modes-zero", "convergence --table-modes 0", 2, "--table-modes", "0"),
    C("convergence-n-modes-too-many", "convergence --table-modes 2 --figure-modes 2 --n-modes 100", 2,
      "--n-modes", "100", "8"),
    C("bases-max-modes-500", "bases --max-modes-per-link 500", 2, "--max-modes-per-link", "500"),
    C("passivity-maps-workers-zero", "passivity-maps --workers 0", 2, "--workers", "0"),
    C("passivity-maps-modes-nan", "passivity-maps --modes-per-link nan", 2, "--modes-per-link", "nan"),
    C("realism-modes-zero", "realism --modes-per-link 0 --out {w}/r", 2, "--modes-per-link", "0", "1 to 10"),
    C("realism-modes-eleven", "realism --modes-per-link 4 11 --out {w}/r", 2, "--modes-per-link", "11",
      "limit of 10", "1 to 10"),
    C("realism-modes-fraction", "realism --modes-per-link 2.5 --out {w}/r", 2, "--modes-per-link", "2.5",
      "not an integer"),
    C("realism-counts-one", "realism --encoder-counts 1 --out {w}/r", 2, "--encoder-counts", "1", ">= 2"),
    C("realism-counts-fraction", "realism --encoder-counts 4096.5 --out {w}/r", 2, "--encoder-counts",
      "4096.5", "not an integer"),
    C("realism-counts-nan", "realism --encoder-counts nan --out {w}/r", 2, "--encoder-counts", "nan"),
    C("realism-duration-zero", "realism --duration 0 --out {w}/r", 2, "--duration", "0", "(0, inf)"),
    C("realism-duration-negative", "realism --duration -1 --out {w}/r", 2, "--duration", "-1"),
    C("tracking-plant-unknown", "tracking --plants rigid:2 --out {w}/t", 2, "--plants", "rigid:2", "design:N"),
    C("tracking-plant-modes", "tracking --plants truth:0 --out {w}/t", 2, "--plants", "truth:0", "truth:N"),
    C("tracking-option-unknown", "tracking --options full+settled --out {w}/t", 2, "--options", "full+settled",
      "flexible+settled"),
    C("tracking-duration-zero", "tracking --duration 0 --out {w}/t", 2, "--duration", "0", "(0, inf)"),
    C("tracking-duration-unsettled", "tracking --scenarios x_translation_c050 --duration 2.2 --out {w}/t", 2,
      "--duration", "2.2", "too short to settle", "2.5"),
    C("tracking-duration-huge", "tracking --duration 1e9 --out {w}/t", 2, "duration", "1e+09"),
    C("simulate-settled-paper", f"{SIM} --reference settled", 2, "controller.reference", "'settled'",
      "feedforward 'flexible'"),
    C("simulate-flexible-static", f"{SIM} --feedforward flexible --reference static", 2, "controller.reference",
      "'static'", "'dynamic'"),
    C("simulate-reference-unknown", f"{SIM} --reference exact", 2, "--reference", "exact", "settled"),
    C("learn-gain-two", f"learn {X} --gain 2 --out {{w}}/l", 2, "--gain", "2", "(0, 2)"),
    C("learn-iterations-zero", f"learn {X} --iterations 0 --out {{w}}/l", 2, "--iterations", "0", "1 to 50"),
    C("learn-torque-pulse", "learn s1_torque_pulse --out {w}/l", 2, "torque pulse", "line or circle"),
    C("realism-duration-huge", "realism --duration 1e9 --out {w}/r", 2, "duration", "1e+09"),
    C("realism-workers-zero", "realism --workers 0 --out {w}/r", 2, "--workers", "0"),
    # --- model files ---------------------------------------------------------------------------
    C("model-missing", "modes --json --model {w}/missing.yaml", 2, "--model", "missing.yaml", "No such file"),
    C("model-directory", "modes --json --model {w}/modeldir", 2, "--model", "modeldir", "directory"),
    C("model-binary", "modes --json --model {w}/binary.yaml", 2, "--model", "binary.yaml", "not a text file"),
    C("model-unreadable", f"modes --json --model {UNREADABLE}", 2, "--model", UNREADABLE, "cannot read"),
    C("model-empty", "modes --json --model {w}/empty.yaml", 2, "empty.yaml", "top level"),
    C("model-basis-nonsense", "modes --json --model {w}/nonsense_basis.yaml", 2,
      "nonsense_basis.yaml", "flexibility.basis", "nonsense"),
    C("model-reference-pose", "modes --json --model {w}/refpose.yaml", 2, "refpose.yaml", "reference_pose",
      "unreachable"),
    C("passivity-model-reference-pose", "passivity --json --model {w}/refpose.yaml --modes-per-link 2", 2,
      "refpose.yaml", "reference_pose", "unreachable"),
    C("model-negative-EI", "modes --json --model {w}/neg_ei.yaml", 2, "neg_ei.yaml", "bodies.B1.link.EI", "-39.3"),
    C("model-string-EI", "modes --json --model {w}/string_ei.yaml", 2, "string_ei.yaml", "EI", "stiff"),
    C("model-nan-EI", "modes --json --model {w}/nan_ei.yaml", 2, "nan_ei.yaml", "EI", "nan"),
    C("model-unknown-key", "modes --json --model {w}/unknown_key_model.yaml", 2, "unknown_key_model.yaml",
      "colour", "unknown key"),
    C("model-malformed-yaml", "modes --json --model {w}/malformed.yaml", 2, "malformed.yaml", "malformed YAML"),
    C("convergence-model-basis", "convergence --out {w}/docs --model {w}/nonsense_basis.yaml", 2,
      "flexibility.basis", "nonsense"),
    C("passivity-maps-model-binary", "passivity-maps --model {w}/binary.yaml --out {w}/maps", 2,
      "binary.yaml", "not a text file"),
    C("simulate-model-binary-not-a-scenario", "simulate {w}/binary.yaml --out {w}/out", 2, "binary.yaml",
      "not a text file"),
    # --- bases ---------------------------------------------------------------------------------
    C("modes-basis-unknown", "modes --json --basis nonsense", 2, "--basis", "nonsense", "legendre"),
    C("simulate-basis-unknown", f"{SIM} --basis nonsense", 2, "--basis", "nonsense"),
    C("modes-polynomial-N8", "modes --json --basis polynomial --modes-per-link 8", 2, "polynomial", "8",
      "ill-conditioned", "legendre"),
    C("passivity-polynomial-default-N", "passivity --json --basis polynomial", 2, "polynomial", "10",
      "ill-conditioned"),
    C("simulate-polynomial-N8", f"{SIM} --basis polynomial --modes-per-link 8", 2, "polynomial", "ill-conditioned"),
    C("convergence-polynomial", "convergence --out {w}/docs --basis polynomial --table-modes 2 10 "
      "--figure-modes 2", 2, "polynomial", "ill-conditioned"),
    C("bases-unknown", "bases --out {w}/docs --bases legendre nonsense", 2, "unknown basis", "nonsense"),
    # --- poses ---------------------------------------------------------------------------------
    C("modes-rho-unreachable", "modes --json --rho -0.3 2.0 0", 2, "--rho", "unreachable"),
    C("passivity-rho-unreachable", "passivity --json --modes-per-link 2 --rho 2 2 0", 2, "--rho", "unreachable"),
    C("modes-rho-unreachable-figures", "modes --rho 5 5 0", 2, "--rho", "unreachable"),
    C("scenario-line-end-unreachable", "simulate {w}/sc_unreachable_end.yaml --no-figures --out {w}/out", 2,
      "end", "1.5"),
    C("scenario-initial-pose-unreachable", "simulate {w}/sc_unreachable_start.yaml --no-figures --duration 0.05 "
      "--out {w}/out", 2, "initial_pose", "2.5", "unreachable"),
    # --- scenario files ------------------------------------------------------------------------
    C("scenario-missing", "simulate {w}/nope.yaml --out {w}/out", 2, "nope.yaml", "does not exist"),
    C("scenario-unknown-name", "simulate x_translation_c999 --out {w}/out", 2, "x_translation_c999",
      "does not exist"),
    C("scenario-directory", "simulate {w}/scenariodir --out {w}/out", 2, "scenariodir", "directory"),
    C("scenario-unreadable", f"simulate {UNREADABLE} --out {{w}}/out", 2, UNREADABLE, "cannot read"),
    C("scenario-empty", "simulate {w}/empty.yaml --out {w}/out", 2, "empty.yaml", "top level"),
    C("scenario-top-level-list", "simulate {w}/sc_list.yaml --out {w}/out", 2, "sc_list.yaml", "top level"),
    C("scenario-malformed-yaml", "simulate {w}/malformed.yaml --out {w}/out", 2, "malformed.yaml", "malformed YAML"),
    C("scenario-name-escape", "simulate {w}/sc_escape.yaml --no-figures --out {w}/a/b/out", 2, "name",
      "../../escape"),
    C("scenario-name-empty", "simulate {w}/sc_noname.yaml --no-figures --out {w}/out", 2, "name", "''"),
    C("scenario-name-hidden", "simulate {w}/sc_hidden.yaml --no-figures --out {w}/out", 2, "name", ".hidden"),
    C("scenario-unknown-key", "simulate {w}/sc_unknown_key.yaml --out {w}/out", 2, "speed", "unknown key"),
    C("scenario-negative-duration", "simulate {w}/sc_negative_duration.yaml --out {w}/out", 2, "duration", "-1"),
    C("scenario-string-duration", "simulate {w}/sc_string_duration.yaml --out {w}/out", 2, "duration", "long"),
    C("scenario-nan-duration", "simulate {w}/sc_nan_duration.yaml --out {w}/out", 2, "duration", "nan"),
    C("scenario-huge-duration", "simulate {w}/sc_huge_duration.yaml --out {w}/out", 2, "duration", "1e+09",
      "steps"),
    C("scenario-yaml-exponent", "simulate {w}/sc_yaml_exponent.yaml --out {w}/out", 2, "duration", "1e9"),
    C("scenario-tiny-step", "simulate {w}/sc_tiny_step.yaml --out {w}/out", 2, "max_step_size", "1e-09"),
    C("scenario-string-seed", "simulate {w}/sc_string_seed.yaml --out {w}/out", 2, "seed", "one"),
    C("scenario-float-modes", "simulate {w}/sc_float_modes.yaml --out {w}/out", 2, "modes_per_link", "2.5"),
    C("scenario-model-missing", "simulate {w}/sc_model_missing.yaml --out {w}/out", 2, "model", "no_such_rig.yaml",
      "does not exist"),
    C("simulate-model-flag-missing", "simulate x_translation_c050 --model no_such_rig.yaml --out {w}/out", 2,
      "model = 'no_such_rig.yaml'", "testbed.yaml"),
    C("scenario-model-directory", "simulate {w}/sc_model_dir.yaml --out {w}/out", 2, "model", "modeldir",
      "directory"),
    C("scenario-model-basis-nonsense", "simulate {w}/sc_model_bad_basis.yaml --no-figures --out {w}/out", 2,
      "nonsense_basis.yaml", "flexibility.basis", "nonsense"),
    C("scenario-basis-nonsense", "simulate {w}/sc_bad_basis.yaml --no-figures --out {w}/out", 2, "basis",
      "nonsense"),
    C("scenario-zeta", "simulate {w}/sc_zeta.yaml --out {w}/out", 2, "controller.zeta", "0.4"),
    C("scenario-C1", "simulate {w}/sc_C1.yaml --out {w}/out", 2, "controller.C1", "1.2"),
    C("scenario-sample-times", "simulate {w}/sc_sample_times.yaml --out {w}/out", 2, "sample_times[1]", "9"),
    C("scenario-log-period", "simulate {w}/sc_log_period.yaml --out {w}/out", 2, "log_period", "10"),
    C("scenario-integrator-scheme", "simulate {w}/sc_wrong_scheme.yaml --out {w}/out", 2, "integrator.scheme",
      "leapfrog"),
    C("scenario-pulse-joint", "simulate {w}/sc_pulse_joint.yaml --out {w}/out", 2, "torque_pulse.joint", "7"),
    # --- the discrete truth plant's stepper ------------------------------------------------------
    C("scenario-stepper-negative-step", "simulate {w}/sc_stepper_negative.yaml --out {w}/out", 2,
      "plant_stepper.time_step", "-0.001", "[0, inf) s"),
    C("scenario-stepper-accuracy", "simulate {w}/sc_stepper_accuracy.yaml --out {w}/out", 2,
      "plant_stepper.accuracy", "0.5", "(0, 0.1)"),
    C("scenario-stepper-not-the-sample-period", "simulate {w}/sc_stepper_period.yaml --out {w}/out", 2,
      "plant_stepper.time_step = 0.002", "sensors.sample_period = 0.001"),
    C("scenario-pulse-off-the-stepper-grid", "simulate {w}/sc_pulse_off_grid.yaml --out {w}/out", 2,
      "torque_pulse.t_off = 0.5012", "plant_stepper.time_step = 0.005"),
    C("scenario-estimator-unknown", "simulate {w}/sc_estimator_kalman.yaml --out {w}/out", 2, "estimator", "kalman"),
    C("scenario-exact-estimator-sampled-sensors", "simulate {w}/sc_exact_sampled.yaml --out {w}/out", 2,
      "estimator = 'exact'", "sensors = 'sampled'", "sensors = 'ideal'"),
    # --- the estimator: a choice, exact only with ideal sensors --------------------------------
    C("simulate-estimator-choice", f"{SIM} --estimator kalman", 2, "--estimator", "kalman", "gauges", "exact"),
    C("simulate-estimator-empty", f"{SIM} --estimator", 2, "--estimator", "expected one argument"),
    C("passivity-estimator-choice", "passivity --json --modes-per-link 2 --estimator Exact", 2, "--estimator",
      "Exact", "gauges", "exact"),
    C("simulate-exact-estimator-sampled-sensors", f"{SIM} --estimator exact --sensors sampled", 2,
      "estimator = 'exact'", "sensors = 'sampled'", "sensors = 'ideal'"),
    C("simulate-exact-estimator-scenario-sampled", f"{SIM} --estimator exact", 2,
      "estimator = 'exact'", "sensors = 'sampled'"),
    # --- flags the scenario does not use -------------------------------------------------------
    C("pulse-mu", "simulate s1_torque_pulse --mu 0.5 --out {w}/out", 2, "--mu", "torque pulse"),
    C("pulse-C1", "simulate s1_torque_pulse --C1 0.3 --out {w}/out", 2, "--C1", "torque pulse"),
    C("pulse-feedforward", "simulate s1_torque_pulse --feedforward full --out {w}/out", 2, "--feedforward"),
    C("pulse-sensors", "simulate s1_torque_pulse --sensors ideal --out {w}/out", 2, "--sensors"),
    C("pulse-no-noise", "simulate s1_torque_pulse --no-noise --out {w}/out", 2, "--no-noise"),
    C("pulse-estimator", "simulate s1_torque_pulse --estimator exact --out {w}/out", 2, "--estimator",
      "torque pulse"),
    C("compare-pulse", "compare s1_torque_pulse --out {w}/cmp", 2, "s1_torque_pulse", "torque pulse"),
    # --- --out: checked before anything runs ----------------------------------------------------
    C("simulate-out-file", f"simulate {X} --out {{w}}/afile", 2, "--out", "afile", "is a file"),
    C("simulate-out-under-file", f"simulate {X} --out {{w}}/afile/sub", 2, "--out", "afile/sub", "under"),
    C("simulate-out-unwritable", f"simulate {X} --out {UNWRITABLE}", 2, "--out", UNWRITABLE, "cannot write"),
    C("simulate-out-foreign-folder", f"simulate {X} --out {{w}}/foreign", 2, "--out", "foreign", "notes.txt"),
    C("simulate-out-working-folder", f"simulate {X} --out .", 2, "--out", "working folder"),
    C("modes-out-file", "modes --out {w}/afile", 2, "--out", "afile", "is a file"),
    C("modes-out-unwritable", f"modes --out {UNWRITABLE}/modes", 2, "--out", UNWRITABLE, "cannot write"),
    C("passivity-out-under-file", "passivity --out {w}/afile/x", 2, "--out", "afile/x", "under"),
    C("convergence-out-file", "convergence --out {w}/afile", 2, "--out", "afile", "is a file"),
    C("bases-out-under-file", "bases --out {w}/afile/docs", 2, "--out", "afile/docs", "under"),
    C("passivity-maps-out-file", "passivity-maps --out {w}/afile", 2, "--out", "afile", "is a file"),
    C("realism-out-file", "realism --out {w}/afile", 2, "--out", "afile", "is a file"),
    C("realism-out-foreign-folder", "realism --out {w}/foreign", 2, "--out", "foreign", "notes.txt"),
    C("compare-out-unwritable", f"compare {X} --out {UNWRITABLE}", 2, "--out", UNWRITABLE, "cannot write"),
    C("animate-out-directory", f"animate {X} --out {{w}}/adir", 2, "--out", "adir", "is a folder"),
    C("animate-out-under-file", f"animate {X} --out {{w}}/afile/a.html", 2, "--out", "afile/a.html", "under"),
    C("animate-out-not-html", f"animate {X} --out {{w}}/anim.txt", 2, "--out", "anim.txt", ".html"),
    C("animate-out-unwritable", f"animate {X} --out {UNWRITABLE}/a.html", 2, "--out", UNWRITABLE, "cannot write"),
    # --- strict files: only a regular file up to the size bound, in UTF-8 ---------------------------
    C("model-fifo", "modes --json --model {w}/model_fifo", 2, "--model", "model_fifo", "FIFO"),
    C("model-dev-zero", "modes --json --model /dev/zero", 2, "--model", "/dev/zero", "character device"),
    C("model-symlink-loop", "modes --json --model {w}/loop_a.yaml", 2, "--model", "loop_a.yaml",
      "symbolic link loop"),
    C("scenario-fifo", "simulate {w}/scenario_fifo.yaml --out {w}/out", 2, "scenario_fifo.yaml", "FIFO"),
    C("scenario-symlink-loop", "simulate {w}/loop_a.yaml --out {w}/out", 2, "loop_a.yaml", "symbolic link loop"),
    C("scenario-beyond-size-bound", "simulate {w}/sc_2mb.yaml --out {w}/out", 2, "sc_2mb.yaml", "2000000 bytes",
      "1 MB"),
    C("sweep-fifo", "sweep {w}/sweep_fifo.yaml --out {w}/s", 2, "sweep_fifo.yaml", "FIFO"),
    C("sweep-dev-zero", "sweep /dev/zero --out {w}/s", 2, "/dev/zero", "character device"),
    C("extends-fifo", "modes --json --model {w}/extends_fifo.yaml", 2, "extends_fifo.yaml", "extends = 'model_fifo'",
      "FIFO"),
    # --- strict files: a key given twice, at any depth, names both lines ------------------------------
    C("model-duplicate-EI", "modes --json --model {w}/dup_ei.yaml", 2, "dup_ei.yaml", "'EI' is given twice",
      "lines 35 and 36"),
    C("model-duplicate-top-level-key", "modes --json --model {w}/dup_top_model.yaml", 2, "dup_top_model.yaml",
      "'elbows' is given twice"),
    C("scenario-duplicate-mu", "simulate {w}/sc_dup_mu.yaml --out {w}/out", 2, "sc_dup_mu.yaml", "'mu' is given twice",
      "lines 16 and 17"),
    C("sweep-duplicate-axis", "sweep {w}/sweep_dup_axis.yaml --out {w}/s", 2, "sweep_dup_axis.yaml",
      "'mu' is given twice", "lines 4 and 6"),
    # --- strict files: aliases, nesting and integers bounded --------------------------------------
    C("model-alias-bomb", "modes --json --model {w}/alias_bomb.yaml", 2, "alias_bomb.yaml", "aliases expand",
      "1000000 nodes"),
    C("sweep-alias-bomb", "sweep {w}/sweep_alias_bomb.yaml --out {w}/s", 2, "sweep_alias_bomb.yaml", "aliases expand"),
    C("sweep-nested-10000-deep", "sweep {w}/sweep_deep.yaml --out {w}/s", 2, "sweep_deep.yaml",
      "nested deeper than 64 levels"),
    C("scenario-400-digit-integer", "simulate {w}/sc_huge_int.yaml --out {w}/out", 2, "sc_huge_int.yaml",
      "an integer of 400 characters", "at most 30 digits"),
    # --- messages that name the file and the field ------------------------------------------------
    C("model-not-utf8", "modes --json --model {w}/latin1_model.yaml", 2, "--model", "latin1_model.yaml",
      "byte 0xe9 at offset", "not UTF-8"),
    C("model-integer-top-level-key", "modes --json --model {w}/int_key_model.yaml", 2, "int_key_model.yaml",
      "top-level key '7' (int)", "a string key"),
    C("model-extends-a-list", "modes --json --model {w}/extends_list.yaml", 2, "extends_list.yaml",
      "extends = 'a_list.yaml'", "not a mapping"),
    C("model-link-1e-6", "modes --json --model {w}/short_link.yaml", 2, "short_link.yaml",
      "bodies.B1.link.length = 1e-06", ">= 0.001 m"),
    # --- bounded work: refused up front with the estimate and the field to change -------------------
    C("sweep-grid-10-million", "sweep {w}/sweep_huge_grid.yaml --out {w}/s", 2, "sweep_huge_grid.yaml",
      "10000000 points", "at most 100000", "axes.mu"),
    C("sweep-random-10-million", "sweep {w}/sweep_huge_random.yaml --out {w}/s", 2, "sweep_huge_random.yaml",
      "samples", "10000000", "100000"),
    C("scenario-log-beyond-memory", "simulate {w}/sc_tiny_log_period.yaml --no-figures --out {w}/out", 2,
      "log_period = 1e-07", "GB", "raise log_period"),
    # --- usage ---------------------------------------------------------------------------------
    C("no-command", "", 2, "no command", stdout=True),
    C("no-command-fresh-process", "", 2, "no command", fresh_process=True, stdout=True),
    C("unknown-command", "simulated x", 2, "simulated", "invalid choice"),
    C("unknown-option", "modes --colour red", 2, "drake-flexloop modes:", "--colour"),
    C("simulate-without-scenario", "simulate", 2, "SCENARIO", "required"),
    C("simulate-sensors-choice", f"simulate {X} --sensors perfect", 2, "--sensors", "perfect"),
    C("passivity-plant-choice", "passivity --plant real", 2, "--plant", "real"),
    C("passivity-maps-only-choice", "passivity-maps --only nothing", 2, "--only", "nothing"),
    C("realism-scenario-unknown", "realism --scenarios x_translation_c050 nonsense --out {w}/r", 2, "--scenarios",
      "nonsense", "circle"),
    C("realism-variant-unknown", ["realism", "--variants", "rig", "rig - gravity", "--out", "{w}/r"], 2,
      "--variants", "'rig - gravity'", "rig - damping"),
    C("realism-counts-without-sensitivity", "realism --encoder-counts 1024 --no-sensitivity --out {w}/r", 2,
      "--encoder-counts", "1024", "--no-sensitivity"),
    C("realism-counts-without-cells", "realism --encoder-counts 1024 --modes-per-link 2 --out {w}/r", 2,
      "--encoder-counts", "1024", "no sensitivity cell"),
    # --- the computation fails: exit 1, no summary left ------------------------------------------
    C("guard-trips", "simulate {w}/sc_guard.yaml --no-figures --duration 0.05 --out {w}/out", 1,
      "diverged", "tip deflection", "guard.max_tip_deflection_fraction"),
    C("explicit-euler-diverges", "simulate {w}/sc_euler.yaml --no-figures --duration 0.5 --out {w}/out", 1,
      "diverged"),
    C("guard-trips-animate", "animate {w}/sc_guard.yaml --duration 0.05 --out {w}/a.html", 1, "diverged"),
    C("guard-trips-fresh-process", "simulate {w}/sc_guard.yaml --no-figures --duration 0.05 --out {w}/out", 1,
      "diverged", fresh_process=True),
    C("bad-input-fresh-process", "modes --rho nan 0.8 0", 2, "--rho", "nan", fresh_process=True),
]


def tree(root: Path) -> dict[str, tuple]:
    """Every path under ``root`` (hidden ones too): folders, and files with their size and modification time."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(root))] = ("folder",) if p.is_dir() else (st.st_size, st.st_mtime_ns)
    return out


def run_cli(argv: list[str], cwd: Path, *, fresh_process: bool = False, timeout: float = 300) -> tuple[int, str, str]:
    """Run ``drake-flexloop argv`` in ``cwd``: (exit status, stdout, stderr)."""
    if fresh_process:
        env = dict(os.environ, MPLBACKEND="Agg")
        proc = subprocess.run([sys.executable, "-m", "drake_flexloop.cli", *argv], cwd=cwd, env=env,
                              capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
        return proc.returncode, proc.stdout, proc.stderr
    out, err = io.StringIO(), io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = main(argv)
            except SystemExit as exc:  # usage errors, as argparse reports them
                status = exc.code
    finally:
        os.chdir(old)
    return status, out.getvalue(), err.getvalue()


#: Progress lines: a run's (``<label>: t = 0.300 / 4 s [  7.5 %], ...``) and a counter's (``convergence, N: 1/2``).
PROGRESS = re.compile(r"^[^:]+: (t = .*%|\d+/\d+( \w+)?(, +[\d.]+ s)?$)")


def error_lines(stderr: str) -> list[str]:
    """The lines of stderr that are not progress lines."""
    return [line for line in stderr.splitlines() if line.strip() and not PROGRESS.match(line)]


@pytest.fixture
def work(tmp_path) -> Path:
    w = tmp_path / "work"
    w.mkdir()
    make_inputs(w)
    return w


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, work: Path):
    """Exit status, one stderr line naming the flag or field and its value, no traceback, nothing written."""
    before = tree(work)
    status, out, err = run_cli(case.args(work), work, fresh_process=case.fresh_process)
    assert "Traceback" not in err, err
    lines = error_lines(err)
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("drake-flexloop"), line
    assert ": error: " in line, line
    for needle in case.needles:
        assert needle in line, (needle, line)
    assert status == case.status, (status, line)
    if case.stdout:
        assert "simulate" in out and "passivity-maps" in out  # the commands are listed
    else:
        assert out == "", out
    assert tree(work) == before, "files were written, changed or left behind"


def test_there_are_at_least_60_cases():
    assert len(CASES) >= 60 and len({c.id for c in CASES}) == len(CASES)


# ---------------------------------------------------------------------------
# Ctrl-C: 130, one line, no traceback, no partial set
# ---------------------------------------------------------------------------


def _interrupt_after(argv: list[str], cwd: Path, ready: str, *, timeout: float = 120) -> tuple[int, str]:
    """Start ``python -m drake_flexloop.cli argv``, send SIGINT once stderr shows ``ready``; (status, stderr)."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "drake_flexloop.cli", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    lines = []
    deadline = time.monotonic() + timeout
    try:
        for line in proc.stderr:
            lines.append(line)
            if ready in line:
                break
            assert time.monotonic() < deadline, "".join(lines)
        else:
            pytest.fail(f"the command ended before printing {ready!r}: {''.join(lines)}")
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=60)
        return proc.returncode, "".join(lines) + rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _assert_interrupted(status: int, stderr: str, command: str):
    assert status == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    lines = error_lines(stderr)
    assert lines[-1] == f"drake-flexloop {command}: interrupted", stderr
    assert sum(line.startswith("drake-flexloop") for line in lines) == 1, stderr


def test_ctrl_c_during_simulate_keeps_the_previous_set(tmp_path):
    """SIGINT during a long run: exit 130, one line, the earlier set untouched, no temporary folder left."""
    out = tmp_path / "out"
    status, _, err = run_cli([*SIM.replace("{w}/out", str(out)).split()], tmp_path)
    assert status == 0, err
    before = tree(tmp_path)
    status, err = _interrupt_after(["simulate", X, "--plant", "truth", "--duration", "100", "--no-figures",
                                    "--out", str(out)], tmp_path, ready=" t = ")
    _assert_interrupted(status, err, "simulate")
    assert tree(tmp_path) == before


def test_ctrl_c_during_realism_leaves_no_set(tmp_path):
    """SIGINT between the study's cells (after the first): exit 130, one line, no --out folder made."""
    status, err = _interrupt_after(["realism", "--scenarios", X, "--modes-per-link", "2", "--variants", "paper",
                                    "rig", "rig - damping", "--duration", "2", "--no-sensitivity", "--workers", "1",
                                    "--out", str(tmp_path / "r")], tmp_path, ready="realism: 1/3 cells")
    _assert_interrupted(status, err, "realism")
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_during_modes_figures(tmp_path):
    """SIGINT during the sweeps of modes: exit 130, one line, no folder made."""
    status, err = _interrupt_after(["modes", "--modes-per-link", "4", "--sweep-points", "400",
                                    "--out", str(tmp_path / "modes")], tmp_path, ready="Fig. 5 sweep")
    _assert_interrupted(status, err, "modes")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# Sets written whole, with their provenance
# ---------------------------------------------------------------------------


def test_no_figures_run_replaces_a_set_with_figures(tmp_path):
    """A --no-figures run into a folder holding a full set leaves the new set only: no old figure remains."""
    out = tmp_path / "out"
    status, _, err = run_cli(["simulate", X, "--duration", "0.05", "--sensors", "ideal", "--out", str(out)], tmp_path)
    assert status == 0, err
    assert {p.name for p in out.iterdir()} == {f"{X}.npz", "summary.json", "fig8_tracking.png",
                                               "fig9_joint_angles.png"}
    status, _, err = run_cli(["simulate", X, "--duration", "0.05", "--no-figures", "--mu", "0.5", "--out", str(out)],
                             tmp_path)
    assert status == 0, err
    assert {p.name for p in out.iterdir()} == {f"{X}.npz", "summary.json"}
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left beside it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["seed"] == 1 and summary["mu"] == 0.5
    prov = summary["provenance"]
    assert prov["scenario"] == X and prov["seed"] == 1
    assert prov["scenario_file"] == f"diagrams/{X}.yaml"  # repository-relative, no path of this machine
    assert prov["overrides"] == {"--duration": 0.05, "--no-figures": True, "--mu": 0.5, "--out": str(out)}
    assert prov["argv"][1:3] == ["simulate", X]
    import drake_flexloop

    assert prov["package_version"] == drake_flexloop.__version__
    if (REPO_ROOT / ".git").exists():
        assert len(prov["git_commit"]) == 40 and isinstance(prov["git_modified"], bool)
    with np.load(out / f"{X}.npz") as data:
        assert json.loads(data["provenance"].item()) == prov


def test_failed_run_keeps_the_previous_set(tmp_path, work):
    """A run stopped by the guard (exit 1) leaves the folder's earlier set as it was, and no summary of its own."""
    out = work / "out"
    status, _, err = run_cli(SIM.replace("{w}", str(work)).split(), work)
    assert status == 0, err
    before = tree(work)
    status, _, err = run_cli(["simulate", str(work / "sc_guard.yaml"), "--no-figures", "--out", str(out)], work)
    assert status == 1 and "diverged" in err
    assert tree(work) == before


def test_modes_set_has_provenance(tmp_path):
    """modes writes its figures and provenance.json as one set, and replaces an earlier set."""
    out = tmp_path / "modes"
    for _ in range(2):
        status, stdout, err = run_cli(["modes", "--modes-per-link", "2", "--sweep-points", "2", "--out", str(out)],
                                      tmp_path)
        assert status == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["fig4_mode_shapes.png", "fig5_nodal_quality_vs_payload.png", "fig6_nodal_quality_vs_y.png",
         "fig7_frequencies_vs_y.png", "provenance.json"])
    assert [p.name for p in tmp_path.iterdir()] == ["modes"]
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # as mkdir makes it, not the 0700 of a temporary folder
    assert {p.stat().st_mode & 0o777 for p in out.iterdir()} == {0o666 & ~umask}
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["command"] == "modes" and prov["overrides"]["--modes-per-link"] == 2
    assert "provenance.json" in stdout


def test_version_and_help_name_the_contract():
    """--version prints the version; --help carries the exit-code contract."""
    import drake_flexloop

    status, out, err = run_cli(["--version"], REPO_ROOT, fresh_process=True)
    assert status == 0 and out.startswith(f"drake-flexloop {drake_flexloop.__version__}") and err == ""
    status, out, _ = run_cli(["--help"], REPO_ROOT)
    assert status == 0
    for text in ("exit status:", "130", "bad input", "divergence guard"):
        assert text in out, text


def _old_set(work: Path) -> dict:
    """A complete earlier set in ``work/out`` (a short run with figures); the tree of ``work``."""
    status, _, err = run_cli(["simulate", X, "--duration", "0.05", "--sensors", "ideal", "--out", str(work / "out")],
                             work)
    assert status == 0, err
    return tree(work)


def test_ctrl_c_while_writing_keeps_the_previous_set(work, monkeypatch):
    """Ctrl-C while the new set is being written (a figure half done): 130, the earlier set intact, no temporary."""
    before = _old_set(work)
    import drake_flexloop.plots.simulation_figures as figures

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(figures, "joint_angles_figure", interrupted)
    status, out, err = run_cli(["simulate", X, "--duration", "0.05", "--sensors", "ideal", "--no-noise",
                                "--out", str(work / "out")], work)
    assert (status, out) == (130, "")
    assert error_lines(err) == ["drake-flexloop simulate: interrupted"]
    assert tree(work) == before


def test_disk_full_while_writing_keeps_the_previous_set(work, monkeypatch):
    """A write that fails after the run (disk full): exit 1, one line naming --out, the earlier set intact."""
    import errno

    before = _old_set(work)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(np, "savez_compressed", full)
    status, out, err = run_cli(["simulate", X, "--duration", "0.05", "--no-figures", "--out", str(work / "out")], work)
    assert (status, out) == (1, "")
    (line,) = error_lines(err)
    assert line.startswith("drake-flexloop simulate: error: cannot write the results to out") and "space" in line
    assert tree(work) == before
