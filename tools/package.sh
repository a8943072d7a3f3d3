#!/usr/bin/env bash
# Builds the Debian package of FlexiStickers (the server/CLI executable, the browser editor, the
# protocol files) into build/: `dpkg -i build/flexistickers_*.deb` then gives /usr/bin/flexistickers,
# which serves /usr/share/flexistickers/web. Its Depends come from the executable's shared libraries.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install_deps.sh
npm ci --prefix web_client --no-audit --no-fund --loglevel=error
npm run --prefix web_client build
bash tools/build.sh -DFLEXI_BUILD_TESTS=OFF -DFLEXI_BUILD_BENCH=OFF
cpack --config build/CPackConfig.cmake -G DEB -B build
ls -1 build/*.deb
