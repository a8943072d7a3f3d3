#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install what is missing, build, write the generated
# demo case (a cylinder model, a synthetic perspective photo of a tapered, bent, textured cylinder,
# 12 constraints), map it and paint it into a textured GLB.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install_deps.sh
bash tools/build.sh -DFLEXI_BUILD_TESTS=OFF -DFLEXI_BUILD_BENCH=OFF
build/flexistickers demo --out demo
build/flexistickers map --mesh demo/model.obj --constraints demo/constraints.json --out demo/mapping.json
build/flexistickers texture --mesh demo/model.obj --image demo/photo.png --constraints demo/constraints.json \
  --out demo/model.glb --atlas-out demo/atlas.png
