#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install what is missing, build, and run the
# texturing server on http://127.0.0.1:8080 with its embedded store in ./flexistickers-data. On the
# first start (empty store) it creates a demo session: a generated mug model, a synthetic
# perspective photo (with a silhouette mask) of a differently shaped mug with printed text, and 8
# constraints, already painted; open http://127.0.0.1:8080/ in a browser for the editor. Any
# further arguments go to `flexistickers serve` (see `build/flexistickers serve --help`); Ctrl+C
# or SIGTERM stops it gracefully.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install_deps.sh
# The browser editor the server serves at / (web_client/dist: the app and the three.js it uses).
npm ci --prefix web_client --no-audit --no-fund --loglevel=error
npm run --prefix web_client build
bash tools/build.sh -DFLEXI_BUILD_TESTS=OFF -DFLEXI_BUILD_BENCH=OFF
exec build/flexistickers serve --data flexistickers-data "$@"
