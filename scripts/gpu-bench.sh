#!/usr/bin/env bash
# The GPU benchmark on a machine with a real GPU and no Rust toolchain (the `device`
# machine of the tool library). Prepare here, once:
#   cargo bench -p stf-gpu --bench kernels --no-run
#   mkdir -p bench-bin && cp "$(ls -t target/release/deps/kernels-* | grep -v '\.d$' | head -1)" bench-bin/kernels
#   mkdir -p bench-bin/data/drop && cp ../shared/data/drop/frame_0030.ply bench-bin/data/drop/
# and fetch the Vulkan loader packages into .gl/ (see the device README). Then run
#   scripts/gpu-bench.sh            (carry: .gl, bench-bin)
set -euo pipefail
cd "$(dirname "$0")/.."
if ! ldconfig -p | grep -q libvulkan.so.1; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -f "$icd" ]; then export VK_DRIVER_FILES="$icd"; fi
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory --format=csv 2>/dev/null || true
# The benchmark reads frame 30 of drop: STF_DATA/drop/frame_0030.ply.
mkdir -p bench-bin/data/drop
[ -f bench-bin/data/drop/frame_0030.ply ] || echo "no drop frame: the benchmark uses a sphere"
STF_DATA="$PWD/bench-bin/data" exec bench-bin/kernels --bench
