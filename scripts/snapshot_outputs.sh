#!/usr/bin/env bash
# Write the JSON of `modes`, `passivity` and `simulate` (every scenario, ideal
# sensors, and sampled with the scenario's seed) into DIR, one file each.
# Used before and after a refactoring: scripts/compare_outputs.py DIR_A DIR_B
# then says whether the numbers agree. Usage: snapshot_outputs.sh DIR [CLI]
set -euo pipefail
out=${1:?usage: snapshot_outputs.sh DIR [drake-flexloop]}
cli=${2:-drake-flexloop}
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$cli" modes --json > "$out/modes.json"
"$cli" modes --json --basis legendre --modes-per-link 4 > "$out/modes_legendre4.json"
"$cli" passivity --json > "$out/passivity_truth.json"
"$cli" passivity --json --plant design --modes-per-link 2 --basis legendre > "$out/passivity_design.json"
for s in x_translation_c025 x_translation_c050 x_translation_c075 circle s1_torque_pulse; do
    if [ "$s" = s1_torque_pulse ]; then sensors=""; else sensors="--sensors ideal"; fi
    "$cli" simulate "$s" --json --no-figures $sensors --out "$tmp/$s-ideal" > "$out/simulate_${s}_ideal.json"
    if [ "$s" != s1_torque_pulse ]; then
        "$cli" simulate "$s" --json --no-figures --sensors sampled --out "$tmp/$s-sampled" > "$out/simulate_${s}_sampled.json"
    fi
done
"$cli" simulate x_translation_c050 --json --no-figures --sensors ideal --plant truth --out "$tmp/l1-truth" > "$out/simulate_x_translation_c050_truth_ideal.json"
"$cli" simulate x_translation_c050 --json --no-figures --feedforward full --out "$tmp/l1-full" > "$out/simulate_x_translation_c050_full_sampled.json"
echo "wrote $(ls "$out" | wc -l) files into $out"
