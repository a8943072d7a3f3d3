#!/usr/bin/env bash
# Installs what is missing, builds everything (tests and benchmarks included) and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install_deps.sh
npm ci --prefix tests/protocol --no-audit --no-fund --loglevel=error
npm ci --prefix tests/export --no-audit --no-fund --loglevel=error
npm ci --prefix tests/server/app --no-audit --no-fund --loglevel=error
npm ci --prefix tests/web_client --no-audit --no-fund --loglevel=error
npm ci --prefix tests/deploy --no-audit --no-fund --loglevel=error
npm ci --prefix web_client --no-audit --no-fund --loglevel=error
npm ci --prefix bench/load --no-audit --no-fund --loglevel=error
npm run --prefix web_client build
bash tools/build.sh -DFLEXI_BUILD_TESTS=ON -DFLEXI_BUILD_BENCH=ON
ctest --test-dir build --output-on-failure -j2
