#!/usr/bin/env bash
# Runs a command against a throwaway PostgreSQL server: initdb into a fresh temporary folder, start it
# on a free local port (and a unix socket in that folder) with fsync and synchronous_commit on,
# create a database, run the command with these variables set, then always stop the server and
# remove the folder:
#   FLEXI_TEST_POSTGRES          libpq conninfo of the database (the store tests' PostgreSQL cases)
#   FLEXI_TEST_POSTGRES_RESTART  a shell command that restarts the server in immediate mode (a crash:
#                                no shutdown checkpoint, WAL recovery at start) and waits until it
#                                accepts connections again
#
#   with_postgres.sh COMMAND [ARG...]    exit status: the command's; 77 when PostgreSQL's server
#                                        binaries are missing (ctest: skipped)
#
# Debian's server binaries live in /usr/lib/postgresql/<major>/bin (apt-get install postgresql;
# tools/install_deps.sh installs it); FLEXI_PG_BIN overrides. initdb refuses to run as root, so as
# root the server runs as the `postgres` user (runuser) in a folder it owns.
set -euo pipefail

bin=${FLEXI_PG_BIN:-}
if [ -z "$bin" ]; then
  for d in /usr/lib/postgresql/15/bin $(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V -r); do
    if [ -x "$d/initdb" ] && [ -x "$d/pg_ctl" ]; then bin=$d; break; fi
  done
fi
if [ -z "$bin" ] || [ ! -x "$bin/initdb" ] || [ ! -x "$bin/pg_ctl" ]; then
  echo "with_postgres.sh: no PostgreSQL server binaries (initdb, pg_ctl) in /usr/lib/postgresql/*/bin:" \
       "apt-get install postgresql (tools/install_deps.sh) -- skipped" >&2
  exit 77
fi
[ $# -gt 0 ] || { echo "usage: with_postgres.sh COMMAND [ARG...]" >&2; exit 2; }

as_pg=()
if [ "$(id -u)" = 0 ]; then
  if ! id postgres >/dev/null 2>&1; then
    echo "with_postgres.sh: running as root, but there is no 'postgres' user to run the server as -- skipped" >&2
    exit 77
  fi
  as_pg=(runuser -u postgres --)
fi

dir=$(mktemp -d "${TMPDIR:-/tmp}/flexi_pg.XXXXXX")
data=$dir/data
log=$dir/server.log
started=0
cleanup() {
  local rc=$?
  if [ "$started" = 1 ]; then
    # Immediate: the cluster is thrown away anyway, no checkpoint to wait for.
    "${as_pg[@]}" "$bin/pg_ctl" -D "$data" -m immediate -w stop >/dev/null 2>&1 || true
  fi
  if [ "$rc" -ne 0 ] && [ -f "$log" ]; then
    echo "---- PostgreSQL server log (last 40 lines) ----" >&2
    tail -n 40 "$log" >&2 || true
  fi
  rm -rf "$dir"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 143' TERM INT
[ ${#as_pg[@]} -eq 0 ] || chown postgres: "$dir"
chmod 700 "$dir"

"${as_pg[@]}" "$bin/initdb" -D "$data" -U postgres -A trust -E UTF8 --locale=C.UTF-8 --no-sync >"$dir/initdb.log" 2>&1 ||
  { cat "$dir/initdb.log" >&2; exit 1; }

# A free port: ask the kernel for one (bind to port 0), then start there; should another process
# take it in between, the start fails and the next round picks another.
free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null ||
    echo $((20000 + RANDOM % 40000))
}
port=
for _ in 1 2 3 4 5; do
  candidate=$(free_port)
  # fsync and synchronous_commit on: the durability the store's contract is tested against.
  if "${as_pg[@]}" "$bin/pg_ctl" -D "$data" -l "$log" -w -t 30 \
       -o "-p $candidate -c listen_addresses=127.0.0.1 -c unix_socket_directories=$dir -c fsync=on -c synchronous_commit=on -c max_connections=100" \
       start >/dev/null 2>&1; then
    port=$candidate
    started=1
    break
  fi
done
[ -n "$port" ] || { echo "with_postgres.sh: PostgreSQL did not start" >&2; exit 1; }

"${as_pg[@]}" "$bin/psql" -h "$dir" -p "$port" -U postgres -d postgres -q -v ON_ERROR_STOP=1 \
  -c "CREATE DATABASE flexi_test" >/dev/null

export FLEXI_TEST_POSTGRES="host=$dir port=$port user=postgres dbname=flexi_test connect_timeout=5"
restart=("${as_pg[@]}" "$bin/pg_ctl" -D "$data" -l "$log" -m immediate -w -t 30 restart)
export FLEXI_TEST_POSTGRES_RESTART="${restart[*]} >/dev/null"
echo "with_postgres.sh: $("$bin/postgres" --version) on port $port ($dir)" >&2

set +e
"$@"
rc=$?
set -e
exit "$rc"
