#!/usr/bin/env bash
# Install the package the way a user does and run its command line from
# elsewhere: the check behind `make install-check`.
#
#   1. create a fresh venv with a Python 3.12 (scripts/find_python.sh);
#   2. build the wheel of this checkout with that venv's pip
#      (`pip wheel . --no-deps`, build isolation on, as `pip install .` does);
#   3. `pip install` the wheel (not editable) into the venv; its dependencies
#      come from PyPI (pip's cache makes the drake wheel quick after once);
#   4. from a temporary directory outside the repository, check that Python
#      imports the installed copy (drake_flexloop.__file__ and data_dir() are
#      inside the venv's site-packages, not the checkout), then run
#        drake-flexloop modes --json
#        drake-flexloop modes --out DIR                       (Figs. 4-7)
#        drake-flexloop simulate x_translation_c050 --no-figures --duration 0.2 --out DIR
#        drake-flexloop simulate x_translation_c050 --duration 0.2 --out DIR  (Figs. 8-9)
#      and, with a user's own files given by path, a copy of the rig and a
#      scenario that names it:
#        drake-flexloop modes --model my_rig.yaml --json
#        drake-flexloop simulate s1_torque_pulse --modes-per-link 6 --no-figures --duration 0.5 --out DIR
#        drake-flexloop sweep smoke --workers 2 --out DIR
#        drake-flexloop simulate my_scenario.yaml --no-figures --duration 0.2 --out DIR
#        drake-flexloop simulate own_law/joint_pd.yaml --no-figures --duration 0.2 --out DIR  (a copy of examples/own_law)
#      checking each exit status and the files each one writes.
#
# The last line is "install-check: PASS" or "install-check: FAIL: <why>" (exit
# status 0 or 1). Everything lives in one temporary directory, removed at the
# end; KEEP_INSTALL_CHECK=1 keeps it (its path is printed). setuptools' build
# folders go there too (DIST_EXTRA_CONFIG), so the build writes nothing into
# the checkout and a stale build/lib cannot put old modules into the wheel.
set -uo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
start=$SECONDS

fail() {
    echo "install-check: FAIL: $*"
    exit 1
}

step() {
    echo
    echo "== install-check: $*"
}

# Run a command, show it, and fail the check if it exits non-zero.
run() {
    echo "+ $*"
    "$@" || fail "\`$*\` exited with status $?"
}

# Fail unless each path named exists and is not empty.
expect_files() {
    local f
    for f in "$@"; do
        [ -s "$f" ] || fail "expected output $f is missing or empty"
    done
}

py=$(bash "$repo/scripts/find_python.sh") || fail "no Python 3.12 (scripts/find_python.sh)"

work=$(mktemp -d "${TMPDIR:-/tmp}/flexloop-install-check.XXXXXX") || fail "mktemp"
case "$work/" in
    "$repo"/*) fail "temporary directory $work is inside the repository; set TMPDIR elsewhere" ;;
esac
if [ "${KEEP_INSTALL_CHECK:-0}" = 1 ]; then
    trap 'echo "install-check: kept $work"' EXIT
else
    trap 'rm -rf "$work"' EXIT
fi

venv=$work/venv
dist=$work/dist
cwd=$work/run
mkdir -p "$dist" "$cwd"
printf '[build]\nbuild_base = %s\n[egg_info]\negg_base = %s\n' "$work/build" "$work" >"$work/build.cfg"
export DIST_EXTRA_CONFIG=$work/build.cfg PIP_DISABLE_PIP_VERSION_CHECK=1
# Nothing from the caller's environment may point Python at the checkout.
unset PYTHONPATH PYTHONHOME VIRTUAL_ENV

step "fresh venv with $py"
run "$py" -m venv "$venv"

step "build the wheel of $repo"
run "$venv/bin/python" -m pip wheel "$repo" --no-deps -q -w "$dist"
wheels=("$dist"/drake_flexloop-*.whl)
[ "${#wheels[@]}" = 1 ] && [ -f "${wheels[0]}" ] || fail "expected one wheel in $dist, found: ${wheels[*]}"
wheel=${wheels[0]}
echo "built $(basename "$wheel")"

step "pip install the wheel (dependencies from PyPI)"
run "$venv/bin/python" -m pip install -q "$wheel"
[ -x "$venv/bin/drake-flexloop" ] || fail "the wheel installed no drake-flexloop command"

cd "$cwd" || fail "cd $cwd"
step "which copy runs (from $cwd)"
run "$venv/bin/python" - "$venv" "$repo" <<'EOF'
import sys
import sysconfig
from pathlib import Path

venv, repo = (Path(p).resolve() for p in sys.argv[1:3])
import drake_flexloop
from drake_flexloop.resources import data_dir

site = Path(sysconfig.get_paths()["purelib"]).resolve()
package = Path(drake_flexloop.__file__).resolve()
print(f"drake_flexloop: {package}")
assert package.is_relative_to(venv), f"drake_flexloop imported from {package}, not from the fresh venv {venv}"
assert not package.is_relative_to(repo), f"drake_flexloop imported from the checkout: {package}"
for kind in ("models", "diagrams"):
    d = data_dir(kind).resolve()
    print(f"data_dir({kind!r}): {d}")
    assert d.is_relative_to(site), f"data_dir({kind!r}) = {d} is not inside site-packages {site}"
    assert d == site / "drake_flexloop" / "data" / kind, d
assert (data_dir("models") / "testbed.yaml").is_file(), "no testbed.yaml in the installed package"
assert sorted(data_dir("diagrams").glob("*.yaml")), "no scenario in the installed package"
EOF

cli=$venv/bin/drake-flexloop

step "drake-flexloop modes --json"
echo "+ $cli modes --json > modes.json"
"$cli" modes --json >modes.json || fail "\`drake-flexloop modes --json\` exited with status $?"
run "$venv/bin/python" -c '
import json, sys
from pathlib import Path
report = json.load(open("modes.json"))
model, venv = Path(report["model"]).resolve(), Path(sys.argv[1]).resolve()
assert model.is_relative_to(venv), f"modes used the rig {model}, not the installed one under {venv}"
f = report["frequencies_hz"]
assert len(f) >= 8 and all(x > 0 for x in f), f
print(f"rig: {model}")
print("first frequencies (Hz):", " ".join(f"{x:.3g}" for x in f[:4]))
' "$venv"

step "drake-flexloop modes (figures)"
run "$cli" modes --out "$cwd/modes"
expect_files "$cwd"/modes/fig{4_mode_shapes,5_nodal_quality_vs_payload,6_nodal_quality_vs_y,7_frequencies_vs_y}.png

step "drake-flexloop simulate x_translation_c050 --no-figures"
run "$cli" simulate x_translation_c050 --no-figures --duration 0.2 --out "$cwd/sim_logs"
expect_files "$cwd/sim_logs/summary.json" "$cwd/sim_logs/x_translation_c050.npz"

step "drake-flexloop simulate x_translation_c050 (figures)"
run "$cli" simulate x_translation_c050 --duration 0.2 --out "$cwd/sim"
expect_files "$cwd/sim/summary.json" "$cwd/sim/x_translation_c050.npz" \
    "$cwd/sim/fig8_tracking.png" "$cwd/sim/fig9_joint_angles.png"

step "drake-flexloop simulate s1_torque_pulse --modes-per-link 6 (the discrete truth plant, compiled in the install)"
run "$cli" simulate s1_torque_pulse --modes-per-link 6 --no-figures --duration 0.5 --out "$cwd/s1"
expect_files "$cwd/s1/summary.json" "$cwd/s1/s1_torque_pulse.npz"

step "drake-flexloop sweep smoke (a shipped sweep file from the wheel, on an embedded Dask cluster)"
run "$cli" sweep smoke --workers 2 --out "$cwd/smoke"
expect_files "$cwd/smoke/results.parquet" "$cwd/smoke/manifest.json"

step "a user's own rig and scenario, by path"
run cp "$repo/models/testbed.yaml" "$cwd/my_rig.yaml"
sed 's|^model:.*|model: my_rig.yaml|; s|^name:.*|name: my_scenario|' \
    "$repo/diagrams/x_translation_c050.yaml" >"$cwd/my_scenario.yaml"
grep -q '^model: my_rig.yaml$' "$cwd/my_scenario.yaml" || fail "could not point my_scenario.yaml at my_rig.yaml"
echo "+ $cli modes --model my_rig.yaml --json > my_modes.json"
"$cli" modes --model my_rig.yaml --json >my_modes.json || fail "\`drake-flexloop modes --model my_rig.yaml --json\` exited with status $?"
run "$venv/bin/python" -c '
import json
from pathlib import Path
mine, shipped = json.load(open("my_modes.json")), json.load(open("modes.json"))
used = Path(mine["model"]).resolve()
assert used == Path("my_rig.yaml").resolve(), f"--model my_rig.yaml used {used}"
assert mine["frequencies_hz"] == shipped["frequencies_hz"], "a copy of the rig gave other frequencies"
'
run "$cli" simulate my_scenario.yaml --no-figures --duration 0.2 --out "$cwd/my_sim"
expect_files "$cwd/my_sim/summary.json"

step "the own-law example: a law of one's own (a copy of examples/own_law/) compiled into the loop"
mkdir -p "$cwd/own_law" && cp "$repo/examples/own_law/joint_pd.py" "$repo/examples/own_law/joint_pd.yaml" "$cwd/own_law/" \
    || fail "could not copy examples/own_law"
sed -i "s#^model: .*#model: null#" "$cwd/own_law/joint_pd.yaml"
run "$cli" simulate "$cwd/own_law/joint_pd.yaml" --no-figures --duration 0.2 --out "$cwd/own_law_run"
expect_files "$cwd/own_law_run/summary.json"
grep -q '"controller": "joint_pd.py:joint_pd"' "$cwd/own_law_run/summary.json" || fail "the own-law run did not run the law"

echo
echo "install-check: PASS ($(basename "$wheel") installed in a fresh venv; CLI run from $cwd; $((SECONDS - start)) s)"
