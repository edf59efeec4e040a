#!/usr/bin/env bash
# The output digests a change that should not move any result is checked against:
#   scripts/output-hashes.sh [STF_BINARY] [WORK_DIR]
# (defaults: target/release/stf, /tmp/stf-hashes). It makes the inputs once in WORK_DIR
# (`drop` frame 30 alone, frame 20 and frames 20–23 subdivided 3×, a `.usda` of `drop`)
# and prints one SHA-256 per output, so that two binaries' runs can be compared with
# `diff`. Needs ../shared/data (or STF_DATA) and about 600 MB in WORK_DIR. The paste
# fingerprints are printed by `cargo bench -p stf-core --bench paste -- --list`.
set -euo pipefail
cd "$(dirname "$0")/.."
stf="$(realpath "${1:-target/release/stf}")"
work="${2:-/tmp/stf-hashes}"
data="${STF_DATA:-../shared/data}"
drop="$data/drop"
mkdir -p "$work/f30" "$work/big1" "$work/big4"
[ -f "$work/f30/frame_0030.ply" ] || cp "$drop/frame_0030.ply" "$work/f30/"
for f in 20 21 22 23; do
  out="$work/big4/frame_00$f.ply"
  [ -f "$out" ] || "$stf" subdivide "$drop/frame_00$f.ply" "$out" --levels 3 >/dev/null
done
[ -e "$work/big1/frame_0020.ply" ] || ln -s "$work/big4/frame_0020.ply" "$work/big1/frame_0020.ply"
[ -f "$work/drop.usda" ] ||
  "$stf" --backend cpu cut "$drop" --feature 0 -o "$work/drop.usda" --format usda >/dev/null
digest() { sha256sum | cut -c1-16; }
# Run from the data's parent and WORK_DIR, as the paths are relative to them in the JSON.
echo "drop          $("$stf" --backend cpu extract "$drop" --json | digest)"
echo "frame 30      $(cd "$work" && "$stf" --backend cpu extract f30 --json | digest)"
echo "1.32M frame   $(cd "$work" && "$stf" --backend cpu extract big1 --json | digest)"
echo "four frames   $(cd "$work" && "$stf" --backend cpu extract big4 --json | digest)"
echo "usda          $(cd "$work" && "$stf" --backend cpu extract drop.usda --json | digest)"
echo "usda 3..5     $(cd "$work" && "$stf" --backend cpu extract drop.usda --frames 3..5 --json | digest)"
rm -rf "$work/fig9"
"$stf" apply examples/figure9/project.json -o "$work/fig9" >/dev/null 2>&1
echo "figure 9      $(cd "$work/fig9" && find . -type f | sort | xargs cat | digest)"
