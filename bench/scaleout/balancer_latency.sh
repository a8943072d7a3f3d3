#!/usr/bin/env bash
# The balancer's added latency (README "Scale-out"): the load client (bench/load/load.mjs) against
# one `flexistickers serve --store postgresql://...` node directly, then through HAProxy with
# deploy/haproxy/haproxy.cfg in front of that node (the other two servers of the file point at
# closed ports, so HAProxy marks them down and hashes every session onto the node: the difference is
# the balancer alone). Run under tests/server/store/with_postgres.sh, which provides PostgreSQL:
#
#   bash tests/server/store/with_postgres.sh bash bench/scaleout/balancer_latency.sh build/flexistickers OUT_DIR
#
# Writes OUT_DIR/direct and OUT_DIR/haproxy (load.mjs results: result.json with the edit->ack and
# edit->frame percentiles). Local only (127.0.0.1), bounded (two 20 s runs).
set -euo pipefail
bin=$(realpath "${1:?usage: balancer_latency.sh FLEXISTICKERS OUT_DIR}")
out=$(realpath -m "${2:?usage: balancer_latency.sh FLEXISTICKERS OUT_DIR}")
root=$(cd "$(dirname "$0")/../.." && pwd)
: "${FLEXI_TEST_POSTGRES:?run under tests/server/store/with_postgres.sh}"
declare -A pg
for kv in $FLEXI_TEST_POSTGRES; do pg[${kv%%=*}]=${kv#*=}; done
store="postgresql:///${pg[dbname]}?host=${pg[host]}&port=${pg[port]}&user=${pg[user]}"
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
node_port=$(free_port); lb_port=$(free_port); dead1=$(free_port); dead2=$(free_port)
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
"$bin" serve --host 127.0.0.1 --port "$node_port" --store "$store" --node-id node1 --no-demo --renderer cpu \
  --max-connections-per-address 0 --max-websockets-per-address 0 2>"$out.node.log" &
pids+=($!)
for _ in $(seq 1 100); do curl -sf "http://127.0.0.1:$node_port/readyz" >/dev/null && break; sleep 0.2; done
BALANCER_LISTEN="127.0.0.1:$lb_port" NODE1_ADDR="127.0.0.1:$node_port" NODE2_ADDR="127.0.0.1:$dead1" \
  NODE3_ADDR="127.0.0.1:$dead2" haproxy -db -f "$root/deploy/haproxy/haproxy.cfg" >"$out.haproxy.log" 2>&1 &
pids+=($!)
sleep 5  # the dead servers marked down (3 checks), node1 up
mkdir -p "$out"
run() {  # run NAME URL
  node "$root/bench/load/load.mjs" --url "$2" --pid "${pids[0]}" --bin "$bin" --sessions 2 --clients 1 --rate 10 \
    --duration 20 --out "$out/$1" --label "$1" >"$out/$1.log" 2>&1
}
run direct "http://127.0.0.1:$node_port"
run haproxy "http://127.0.0.1:$lb_port"
echo "results in $out/direct and $out/haproxy"
