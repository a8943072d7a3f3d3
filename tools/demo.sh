#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install what is missing, build, and map the
# generated demo case (a perspective photo of a tapered cylinder onto a cylinder model).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install_deps.sh
bash tools/build.sh -DFLEXI_BUILD_TESTS=OFF -DFLEXI_BUILD_BENCH=OFF
build/flexistickers demo --out demo
build/flexistickers map --mesh demo/model.obj --constraints demo/constraints.json --out demo/mapping.json
