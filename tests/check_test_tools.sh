#!/usr/bin/env bash
# ctest `tools.installed`: fails, naming each one, when a tool that `tools/test.sh` installs for the
# tests is missing. The tests that use a tool skip without it (GTEST_SKIP or exit 77, with the
# reason), so that a developer without it sees skips; this one test makes the same gap a failure,
# so that CI (which runs tools/test.sh) cannot go green with those checks skipped.
#
#   check_test_tools.sh SOURCE_DIR NODE_EXECUTABLE DRACO_DECODER_EXECUTABLE
#
# NODE_EXECUTABLE and DRACO_DECODER_EXECUTABLE are what CMake found at configure time (empty when
# nothing was found): the tests use those paths, so a tool installed after configuring still
# needs a re-configure.
set -u
src=${1:?source dir}
node=${2-}
draco=${3-}
chromium=${FLEXI_CHROMIUM:-/usr/bin/chromium}
missing=0

need() {  # need WHAT HOW COMMAND...: ok when COMMAND succeeds
  local what=$1 how=$2
  shift 2
  if "$@" >/dev/null 2>&1; then
    echo "ok:      $what"
  else
    echo "MISSING: $what ($how)"
    missing=$((missing + 1))
  fi
}

need "node (found at configure time: '${node}')" "apt-get install nodejs, then re-run cmake" \
  test -n "$node" -a -x "$node"
need "node 20 or newer (playwright-core needs it)" "bash tools/node20.sh, then re-run cmake" \
  "${node:-false}" -e 'process.exit(Number(process.versions.node.split(".")[0]) >= 20 ? 0 : 1)'
need "draco_decoder (found at configure time: '${draco}')" "apt-get install draco, then re-run cmake" \
  test -n "$draco" -a -x "$draco"
need "chromium at $chromium" "apt-get install chromium" test -x "$chromium"
# The PostgreSQL store's tests start their own server (tests/server/store/with_postgres.sh).
need "PostgreSQL server binaries (initdb, pg_ctl in /usr/lib/postgresql/*/bin)" "apt-get install postgresql" \
  bash -c 'for d in /usr/lib/postgresql/*/bin; do [ -x "$d/initdb" ] && [ -x "$d/pg_ctl" ] && exit 0; done; exit 1'
# The balancers of a scale-out deployment: their configuration checks and the failover test.
need "haproxy" "apt-get install haproxy" bash -c 'command -v haproxy || test -x /usr/sbin/haproxy'
need "nginx" "apt-get install nginx-light" bash -c 'command -v nginx || test -x /usr/sbin/nginx'
# The npm packages: every `npm ci --prefix DIR` of tools/test.sh, each dependency of DIR/package.json
# present in DIR/node_modules (ajv for the schema check, gltf-validator, ws, playwright-core, ...).
while read -r dir; do
  if [ ! -f "$src/$dir/package.json" ]; then
    need "$dir/package.json" "tools/test.sh installs from it" false
    continue
  fi
  deps=$("${node:-node}" -e '
    const p = require(process.argv[1]);
    console.log(Object.keys({...p.dependencies, ...p.devDependencies}).join("\n"));' "$src/$dir/package.json" 2>/dev/null)
  [ -n "$deps" ] || need "the dependencies of $dir/package.json (read with node)" "install node" false
  for dep in $deps; do
    need "$dep in $dir/node_modules" "npm ci --prefix $dir" test -f "$src/$dir/node_modules/$dep/package.json"
  done
done < <(sed -n 's/^npm ci --prefix \([^ ]*\).*/\1/p' "$src/tools/test.sh")
need "the web client's build, web_client/dist/index.html" \
  "npm ci --prefix web_client && npm run --prefix web_client build" test -f "$src/web_client/dist/index.html"

if [ "$missing" -gt 0 ]; then
  echo "$missing tool(s) missing: the tests that need them were skipped. bash tools/test.sh installs them all."
  exit 1
fi
echo "every tool the tests use is installed"
