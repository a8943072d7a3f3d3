#!/usr/bin/env bash
# Installs the Debian 12 packages FlexiStickers builds and tests with, only those missing.
# Run as root (or with sudo). Safe to run repeatedly: it does nothing when all are present.
set -euo pipefail
packages=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev            # dense and sparse linear algebra
  libsuitesparse-dev       # CHOLMOD: supernodal Cholesky for the heat method
  libopenblas-dev libmetis-dev  # fast BLAS and fill-reducing ordering for CHOLMOD
  nlohmann-json3-dev       # JSON (also the glTF 2.0 / GLB reader's parser)
  libdraco-dev draco       # Draco meshes (.drc) and the reference draco tools
  libcli11-dev             # command line
  libopenimageio-dev       # image reading/writing (PNG, JPEG, TIFF, EXR, WebP), EXIF orientation
  libtbb-dev               # work-stealing parallel loops of the CPU renderer
  zlib1g-dev               # deflate for the OBJ download (ZIP)
  libegl-dev libopengl-dev libegl-mesa0 libgl1-mesa-dri  # headless OpenGL 4.5 (EGL surfaceless, llvmpipe)
  libboost1.74-dev libboost-system1.74-dev  # Beast/Asio: HTTP and WebSocket server
  libsqlite3-dev           # the server's embedded session store (WAL, one file per data directory)
  libpq-dev                # libpq: the shared session store on PostgreSQL (--store postgresql://...)
  postgresql               # PostgreSQL 15 server: its store tests start one (tests/server/store/with_postgres.sh)
  haproxy nginx-light      # the balancers of deploy/haproxy and deploy/nginx: their checks and the failover test
  libssl-dev               # libcrypto's SHA-256: content ids of the stored assets
  libgtest-dev libgmock-dev libbenchmark-dev  # tests and benchmarks
  nodejs npm               # the JSON Schema reference validator (ajv) used by the protocol tests
  chromium fonts-dejavu-core  # headless browser for the web editor's tests; a known font for its page text
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# Node and npm may come from elsewhere than Debian (e.g. a preinstalled Node 20); accept any working
# one here (node20.sh below makes sure a new enough node is there).
if command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1; then
  missing=("${missing[@]/nodejs}"); missing=("${missing[@]/npm}")
fi
todo=()
for p in "${missing[@]}"; do [ -n "$p" ] && todo+=("$p"); done
if [ ${#todo[@]} -gt 0 ]; then
  echo "installing: ${todo[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # Debian's postgresql package creates and starts a cluster of its own on port 5432; the tests
  # start their own throwaway one and the server is pointed at an existing database, so none here.
  if [[ " ${todo[*]} " == *" postgresql "* ]] && [ ! -e /etc/postgresql-common/createcluster.conf ]; then
    mkdir -p /etc/postgresql-common
    echo "create_main_cluster = false" > /etc/postgresql-common/createcluster.conf
  fi
  apt-get update -q
  apt-get install -y -q --no-install-recommends -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold "${todo[@]}"
fi

# Node.js 20 or newer for the browser tests (playwright-core needs it). Debian 12's own nodejs is
# 18: then the official Node 20 binaries come from the npm registry (the node-linux-* packages)
# into tools/.node, which CMake's find_program (tests/CMakeLists.txt) prefers to the system one.
# The system npm keeps installing packages; only running them needs the newer node.
bash "$(dirname "$0")/node20.sh"
