#!/usr/bin/env bash
# The offline pipeline, from a fresh Debian 12 machine: install what is missing, build, write the
# generated demo case (the server's demo: a mug model, a synthetic perspective photo of a wider,
# flared mug printed with text, its silhouette mask, 8 constraints), map it and paint it into a
# textured GLB (demo/model.glb) and its atlas (demo/atlas.png).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install_deps.sh
bash tools/build.sh -DFLEXI_BUILD_TESTS=OFF -DFLEXI_BUILD_BENCH=OFF
build/flexistickers demo --scene mug --out demo
build/flexistickers map --mesh demo/model.obj --constraints demo/constraints.json --out demo/mapping.json
build/flexistickers texture --mesh demo/model.obj --image demo/photo.png --mask demo/mask.png \
  --constraints demo/constraints.json --out demo/model.glb --atlas-out demo/atlas.png
