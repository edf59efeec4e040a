#!/bin/sh
# Builds a fuzz target with libFuzzer's coverage instrumentation on stable Rust (the flags
# cargo-fuzz passes, without AddressSanitizer, which needs nightly: the decoders are safe
# Rust, the analysis' unsafe of ARCHITECTURE.md D26 is checked for panics only) and runs it:
#   fuzz/run.sh decode_clip -max_total_time=600
set -eu
cd "$(dirname "$0")"
target="$1"; shift
# An explicit target keeps the flags off build scripts (as cargo-fuzz does).
triple="$(rustc -vV | sed -n 's/^host: //p')"
RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares -Cdebug-assertions -Coverflow-checks" \
  cargo build --release --target "$triple" --bin "$target"
mkdir -p "corpus/$target"
./target/"$triple"/release/"$target" "corpus/$target" "$@"
