"""The strict reader of the YAML inputs (drake_flexloop.model.strict_files) and the loaders that use it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from drake_flexloop.model import strict_files as sf
from drake_flexloop.model.strict_files import (MAX_DEPTH, MAX_FILE_BYTES, MAX_INT_DIGITS, StrictFileError,
                                               StrictYamlError, cut_text, load_yaml, read_text, shown)

REPO_ROOT = Path(__file__).resolve().parents[2]
TESTBED = REPO_ROOT / "models" / "testbed.yaml"


def _bomb(levels: int = 10, width: int = 30) -> str:
    """Nested aliases ("billion laughs"): width ** levels nodes in about 3 kB."""
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


# --- reading: a regular file up to the bound, UTF-8 ------------------------------------------------------


def test_reads_a_regular_file(tmp_path):
    (tmp_path / "a.yaml").write_text("a: 1\n", encoding="utf-8")
    assert read_text(tmp_path / "a.yaml") == "a: 1\n"


def test_refuses_a_fifo_without_waiting(tmp_path):
    os.mkfifo(tmp_path / "pipe")
    t0 = time.monotonic()
    with pytest.raises(StrictFileError, match="FIFO") as err:
        read_text(tmp_path / "pipe", what="model file")
    assert time.monotonic() - t0 < 1.0
    assert str(tmp_path / "pipe") in str(err.value) and "model file" in str(err.value)


@pytest.mark.parametrize("path, reason", [("/dev/zero", "character device"), ("/", "directory")])
def test_refuses_devices_and_directories(path, reason):
    with pytest.raises(StrictFileError, match=reason):
        read_text(path)


def test_refuses_a_symlink_loop(tmp_path):
    os.symlink("b", tmp_path / "a")
    os.symlink("a", tmp_path / "b")
    with pytest.raises(StrictFileError, match="symbolic link loop") as err:
        read_text(tmp_path / "a")
    assert err.value.path == str(tmp_path / "a")
    assert isinstance(err.value, OSError) and isinstance(err.value, ValueError)


def test_refuses_a_file_beyond_the_size_bound(tmp_path):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(StrictFileError, match=f"{MAX_FILE_BYTES + 1} bytes, more than the bound"):
        read_text(big)
    (tmp_path / "edge.yaml").write_bytes(b"#" * MAX_FILE_BYTES)  # exactly the bound is read
    assert len(read_text(tmp_path / "edge.yaml")) == MAX_FILE_BYTES


def test_non_utf8_names_the_byte_and_its_offset(tmp_path):
    (tmp_path / "latin1.yaml").write_bytes("a: caf\xe9\n".encode("latin-1"))
    with pytest.raises(StrictFileError, match=r"byte 0xe9 at offset 6 is not UTF-8") as err:
        read_text(tmp_path / "latin1.yaml")
    assert "latin1.yaml" in str(err.value)


def test_missing_file_names_it(tmp_path):
    with pytest.raises(StrictFileError, match="No such file") as err:
        read_text(tmp_path / "missing.yaml")
    assert "missing.yaml" in str(err.value)


# --- parsing: no key twice, bounded aliases, depth and integers ------------------------------------------


def test_duplicate_key_at_any_depth_names_the_key_and_both_lines():
    text = "a:\n  b:\n    c: 1\n    d: 2\n    c: 3\n"
    with pytest.raises(StrictYamlError) as err:
        load_yaml(text, source="f.yaml")
    assert str(err.value).startswith("f.yaml: line 5: key 'c' is given twice (lines 3 and 5)")


def test_duplicate_top_level_key_and_in_a_list_item():
    with pytest.raises(StrictYamlError, match="key 'mu' is given twice .lines 1 and 2."):
        load_yaml("mu: 0.8\nmu: 0.3\n", source="s")
    with pytest.raises(StrictYamlError, match="key 'x' is given twice .lines 2 and 3."):
        load_yaml("- {y: 1}\n- x: 1\n  x: 2\n", source="s")


def test_merge_keys_still_merge_and_may_be_overridden():
    assert load_yaml("base: &b {a: 1, b: 2}\nc:\n  <<: *b\n  a: 3\n") == {"base": {"a": 1, "b": 2},
                                                                        "c": {"a": 3, "b": 2}}


def test_alias_bomb_is_refused_at_once():
    text = _bomb()
    assert len(text) < 4000
    t0 = time.monotonic()
    with pytest.raises(StrictYamlError, match="aliases expand to more than"):
        load_yaml(text, source="bomb.yaml")
    assert time.monotonic() - t0 < 1.0


def test_a_few_aliases_are_fine():
    assert load_yaml("a: &x [1, 2]\nb: *x\nc: *x\n") == {"a": [1, 2], "b": [1, 2], "c": [1, 2]}


def test_a_cyclic_alias_is_refused():
    with pytest.raises(StrictYamlError, match="cycle"):
        load_yaml("a: &x [1, *x]\n")


def test_nesting_is_bounded_flow_block_and_through_aliases():
    assert load_yaml("[" * MAX_DEPTH + "]" * MAX_DEPTH) is not None
    for text in ("[" * 10_000, "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1)):
        with pytest.raises(StrictYamlError, match=f"nested deeper than {MAX_DEPTH} levels"):
            load_yaml(text)
    deep = "[" * 40 + "1" + "]" * 40
    with pytest.raises(StrictYamlError, match="once its aliases are expanded"):
        load_yaml(f"a: &d {deep}\nb: " + "[" * 40 + "*d" + "]" * 40 + "\n")


def test_integers_are_bounded():
    assert load_yaml("a: " + "9" * MAX_INT_DIGITS) == {"a": int("9" * MAX_INT_DIGITS)}
    with pytest.raises(StrictYamlError, match="an integer of 400 characters"):
        load_yaml("a: " + "7" * 400, source="s")


def test_top_level_keys_are_strings():
    for text, key in (("7: seven\n", "'7' (int)"), ("null: 1\n", "(null)"), ("[a, b]: 1\n", "a sequence")):
        with pytest.raises(StrictYamlError, match="top-level key") as err:
            load_yaml(text, source="s")
        assert key in str(err.value)
    assert load_yaml("a: {7: seven}") == {"a": {7: "seven"}}  # below the top level a loader checks


def test_drake_conventions_tags_and_private_keys():
    assert load_yaml("_t: &t {a: 1}\nb: *t\n", drake_tags=True, private=False) == {"b": {"a": 1}}
    assert load_yaml("b: !Gaussian {mean: 1.0}\n", drake_tags=True) == {"b": {"mean": 1.0, "_tag": "!Gaussian"}}
    with pytest.raises(StrictYamlError, match="malformed YAML"):
        load_yaml("b: !Gaussian {mean: 1.0}\n")  # the sweep files' safe loader knows no tag


def test_malformed_yaml_is_one_line_naming_the_source():
    with pytest.raises(StrictYamlError) as err:
        load_yaml("name: [unclosed\n  controller: {C1: 0.5\n", source="m.yaml")
    assert str(err.value).startswith("m.yaml: malformed YAML:") and "\n" not in str(err.value)


def test_shown_cuts_long_values():
    assert shown("abc") == "'abc'" and shown(0.5) == "0.5" and shown([-0.3, 0.8, 0.0]) == "[-0.3, 0.8, 0.0]"
    long = shown("x" * 10_000_000)
    assert len(long) < 120 and "10000000 characters" in long
    assert len(shown(list(range(1_000_000)))) < 120
    assert len(shown({"a": [[[[[1]]]]] * 1000})) < 120
    assert cut_text("y" * 1000, 50).endswith("... (1000 characters)")


# --- the loaders use it --------------------------------------------------------------------------------


def test_model_file_duplicate_key_names_the_file_and_the_lines(tmp_path):
    from drake_flexloop.model.rig_loading import load_rig

    text = TESTBED.read_text(encoding="utf-8").replace("EI: 39.3", "EI: 39.3\n      EI: 19.65", 1)
    (tmp_path / "m.yaml").write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=r"m.yaml: line 36: key 'EI' is given twice \(lines 35 and 36\)"):
        load_rig(tmp_path / "m.yaml")


def test_extends_onto_a_non_mapping_or_a_fifo_names_the_file_and_the_field(tmp_path):
    from drake_flexloop.model.rig_loading import load_rig

    (tmp_path / "list.yaml").write_text("- 1\n", encoding="utf-8")
    (tmp_path / "empty.yaml").write_text("", encoding="utf-8")
    os.mkfifo(tmp_path / "pipe.yaml")
    for base, needle in (("list.yaml", "holds a list"), ("empty.yaml", "holds nothing"), ("pipe.yaml", "FIFO")):
        (tmp_path / "m.yaml").write_text(f"extends: {base}\n", encoding="utf-8")
        with pytest.raises(ValueError) as err:
            load_rig(tmp_path / "m.yaml")
        message = str(err.value)
        assert message.startswith(f"{tmp_path / 'm.yaml'}: extends = '{base}'") and needle in message, message


def test_extends_a_duplicate_key_names_the_base_file(tmp_path):
    from drake_flexloop.model.rig_loading import load_rig

    (tmp_path / "base.yaml").write_text("a: 1\na: 2\n", encoding="utf-8")
    (tmp_path / "m.yaml").write_text("extends: base.yaml\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"base.yaml: line 2: key 'a' is given twice"):
        load_rig(tmp_path / "m.yaml")


def test_scenario_duplicate_key_and_non_regular_file(tmp_path):
    from drake_flexloop.experiments.scenario import load_scenario

    text = (REPO_ROOT / "diagrams" / "x_translation_c050.yaml").read_text(encoding="utf-8")
    text = text.replace("model: ../models/rig.yaml", f"model: {REPO_ROOT / 'models' / 'rig.yaml'}")
    (tmp_path / "s.yaml").write_text(text.replace("  mu: 0.8", "  mu: 0.8\n  mu: 0.3"), encoding="utf-8")
    with pytest.raises(ValueError, match=r"s.yaml: line 17: key 'mu' is given twice \(lines 16 and 17\)"):
        load_scenario(tmp_path / "s.yaml")
    os.mkfifo(tmp_path / "pipe.yaml")
    with pytest.raises(StrictFileError, match="FIFO"):
        load_scenario(tmp_path / "pipe.yaml")


def test_sweep_duplicate_axis_and_bounded_grid(tmp_path):
    from drake_flexloop.sweeps.spec import MAX_POINTS, SweepFileError, load_sweep_text

    with pytest.raises(SweepFileError, match=r"key 'mu' is given twice \(lines 4 and 6\)"):
        load_sweep_text("name: d\ncompute: passivity\naxes:\n  mu: [0.5, 0.6]\n  C1: [0.3]\n  mu: [0.5]\n")
    t0 = time.monotonic()
    with pytest.raises(SweepFileError, match=f"10000000 points .mu 10000 x C1 1000.; valid: at most {MAX_POINTS}"):
        load_sweep_text("name: g\ncompute: passivity\naxes:\n  mu: {start: 0.0, stop: 1.0, num: 10000}\n"
                        "  C1: {start: 0.1, stop: 0.9, num: 1000}\n")
    assert time.monotonic() - t0 < 1.0


def test_error_messages_cut_the_value(tmp_path):
    from drake_flexloop.model.rig_loading import load_rig_from_string
    from drake_flexloop.sweeps.spec import SweepFileError, load_sweep_text

    text = TESTBED.read_text(encoding="utf-8").replace("EI: 39.3", 'EI: "' + "s" * 100_000 + '"', 1)
    with pytest.raises(ValueError) as err:
        load_rig_from_string(text, source="m.yaml")
    assert "bodies.B1.link.EI" in str(err.value) and len(str(err.value)) < 400
    with pytest.raises(SweepFileError) as err:
        load_sweep_text("name: d\ncompute: passivity\naxes:\n  mu: ['" + "x" * 100_000 + "']\n")
    assert "axes.mu[0]" in str(err.value) and len(str(err.value)) < 300


def test_sweep_error_column_is_cut(monkeypatch):
    from drake_flexloop.sweeps import points

    def fails(point):
        raise ValueError("x = " + "9" * 1_000_000 + " is out of range")

    monkeypatch.setitem(points._COMPUTE, "passivity", fails)
    row = points.compute_point("passivity", {"mu": 0.8})
    assert row["status"] == "failed" and row["error"].startswith("ValueError: x = 999")
    assert len(row["error"]) <= points.MAX_ERROR_CHARS + 30 and "characters)" in row["error"]


# --- memory and time of the refusals, measured in a process of their own ---------------------------------

_MEASURE = textwrap.dedent("""
    import json, resource, sys, time
    t0 = time.monotonic()
    kind, text = sys.argv[1], sys.stdin.read()
    try:
        if kind == "yaml":
            from drake_flexloop.model.strict_files import load_yaml
            load_yaml(text, source="x")
        else:
            from drake_flexloop.sweeps.spec import load_sweep_text
            load_sweep_text(text, source="x")
        refused = False
    except ValueError:
        refused = True
    print(json.dumps({"refused": refused, "seconds": time.monotonic() - t0,
                      "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
""")


@pytest.mark.parametrize("kind, text", [
    ("yaml", _bomb()),
    ("sweep", "name: g\ncompute: passivity\naxes:\n  mu: {start: 0.0, stop: 1.0, num: 10000}\n"
              "  C1: {start: 0.1, stop: 0.9, num: 1000}\n"),
], ids=["alias-bomb", "grid-of-10-million"])
def test_refusals_stay_small_and_fast(kind, text):
    """The billion-laughs file and a 10^7-point grid are refused in well under 60 s and 2 GB (the process's
    own peak memory, imports included)."""
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    proc = subprocess.run([sys.executable, "-c", _MEASURE, kind], input=text, capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["refused"] and got["seconds"] < 10 and got["max_rss_mb"] < 500, got


def test_module_bounds_are_stated():
    assert (sf.MAX_FILE_BYTES, sf.MAX_DEPTH, sf.MAX_INT_DIGITS, sf.MAX_SHOWN_CHARS) == (1_000_000, 64, 30, 80)
