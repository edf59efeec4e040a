#!/bin/sh
# Builds every fuzz target with libFuzzer's coverage instrumentation on stable Rust (see
# run.sh) and runs each for SECONDS (default 15) from its seeds, then prints one line per
# target: executions, seconds, coverage edges, features, crashes. A crash fails the run and
# leaves its input in fuzz/artifacts/<target>/; copy it into fuzz/regressions/<target>/ so
# `cargo test -p stf-core --test fuzz_corpus` keeps it fixed.
#   fuzz/ci.sh [SECONDS] [TARGET...]
set -eu
cd "$(dirname "$0")"
secs="${1:-15}"
[ $# -gt 0 ] && shift
targets="${*:-read_ply read_obj read_gltf read_glb read_bobj read_usda read_project decode_clip decode_features decode_partial}"
triple="$(rustc -vV | sed -n 's/^host: //p')"
# Where cargo puts the binaries: CARGO_TARGET_DIR when set (relative to this folder, as
# cargo takes it here), else this folder's target/.
bin="${CARGO_TARGET_DIR:-target}/$triple/release"
RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares -Cdebug-assertions -Coverflow-checks" \
  cargo build --quiet --release --target "$triple" --bins
failed=0
printf '%-16s %10s %6s %7s %7s %8s\n' target execs secs edges features crashes
for t in $targets; do
  mkdir -p "corpus/$t" "artifacts/$t" "seeds/$t"
  log="$(mktemp)"
  status=0
  "$bin/$t" "corpus/$t" "seeds/$t" -max_total_time="$secs" \
    -max_len=65536 -rss_limit_mb=2048 -timeout=20 -print_final_stats=1 \
    -artifact_prefix="artifacts/$t/" >"$log" 2>&1 || status=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 | cut -d' ' -f2)
  ft=$(grep -o 'ft: [0-9]*' "$log" | tail -n 1 | cut -d' ' -f2)
  crashes=$(find "artifacts/$t" -type f | wc -l | tr -d ' ')
  printf '%-16s %10s %6s %7s %7s %8s\n' "$t" "${execs:-?}" "$secs" "${cov:-?}" "${ft:-?}" "$crashes"
  if [ "$status" -ne 0 ] || [ "$crashes" -ne 0 ]; then
    failed=1
    tail -n 40 "$log"
  fi
  rm -f "$log"
done
exit "$failed"
