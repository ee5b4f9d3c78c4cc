#!/usr/bin/env bash
# Render the reference EXRs of the scenes in this folder (tests/references.rs reads them).
# Needs: pip install mitsuba bpy; apt-get install libllvm19.
set -euo pipefail
cd "$(dirname "$0")"
export DRJIT_LIBLLVM_PATH=${DRJIT_LIBLLVM_PATH:-/usr/lib/x86_64-linux-gnu/libLLVM-19.so}
SPP=${SPP:-16384}
out=../references
mkdir -p "$out"
for scene in textured mirror smooth glossy; do
    python3 ../mitsuba/tessera2mitsuba.py "$scene/scene.toml" "$out/materials-$scene-mitsuba3.exr" --spp "$SPP" --passes 16
done
for scene in glass cutout; do
    python3 ../cycles/tessera2cycles.py "$scene/scene.toml" "$out/materials-$scene-cycles.exr" --spp "$SPP" --passes 16
done
