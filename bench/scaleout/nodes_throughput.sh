#!/usr/bin/env bash
# Throughput per node behind HAProxy (README "Scale-out"): the load client (bench/load/load.mjs)
# through deploy/haproxy/haproxy.cfg against 1, 2 and 3 `flexistickers serve --store postgresql://`
# nodes (the file's remaining servers point at closed ports and are marked down). The nodes share
# this machine's cores, so what it shows is how the work spreads (frames per second per node,
# edit-to-frame p50/p99 through the balancer), not a speed-up. Run under
# tests/server/store/with_postgres.sh, which provides PostgreSQL:
#
#   bash tests/server/store/with_postgres.sh bash bench/scaleout/nodes_throughput.sh build/flexistickers OUT_DIR
#
# Writes OUT_DIR/nodes-N (load.mjs results) and prints one line per node count. Local only
# (127.0.0.1), bounded (three 20 s runs).
set -euo pipefail
bin=$(realpath "${1:?usage: nodes_throughput.sh FLEXISTICKERS OUT_DIR}")
out=$(realpath -m "${2:?usage: nodes_throughput.sh FLEXISTICKERS OUT_DIR}")
root=$(cd "$(dirname "$0")/../.." && pwd)
: "${FLEXI_TEST_POSTGRES:?run under tests/server/store/with_postgres.sh}"
declare -A pg
for kv in $FLEXI_TEST_POSTGRES; do pg[${kv%%=*}]=${kv#*=}; done
store="postgresql:///${pg[dbname]}?host=${pg[host]}&port=${pg[port]}&user=${pg[user]}"
free_port() { node -e 'const s=require("net").createServer().listen(0,"127.0.0.1",()=>{console.log(s.address().port);s.close()})'; }
mkdir -p "$out"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; pids=(); }
trap cleanup EXIT
for n in 1 2 3; do
  ports=()
  for k in 1 2 3; do ports+=("$(free_port)"); done
  for ((k = 0; k < n; ++k)); do
    "$bin" serve --host 127.0.0.1 --port "${ports[$k]}" --store "$store" --node-id "node$((k + 1))" --no-demo \
      --renderer cpu --render-threads 1 --max-connections-per-address 0 --max-websockets-per-address 0 \
      2>"$out/nodes-$n.node$((k + 1)).log" &
    pids+=($!)
  done
  for ((k = 0; k < n; ++k)); do
    for _ in $(seq 1 100); do curl -sf "http://127.0.0.1:${ports[$k]}/readyz" >/dev/null && break; sleep 0.2; done
  done
  lb=$(free_port)
  BALANCER_LISTEN="127.0.0.1:$lb" NODE1_ADDR="127.0.0.1:${ports[0]}" NODE2_ADDR="127.0.0.1:${ports[1]}" \
    NODE3_ADDR="127.0.0.1:${ports[2]}" haproxy -db -f "$root/deploy/haproxy/haproxy.cfg" >"$out/nodes-$n.haproxy.log" 2>&1 &
  pids+=($!)
  sleep 5  # down servers marked down (3 checks), the live ones up
  node "$root/bench/load/load.mjs" --url "http://127.0.0.1:$lb" --bin "$bin" --sessions 6 --clients 1 --rate 20 \
    --duration 20 --out "$out/nodes-$n" --label "nodes-$n" >"$out/nodes-$n.log" 2>&1 || true
  node -e '
    const r = require(process.argv[1] + "/result.json"), n = Number(process.argv[2]);
    const e = r.latency.editToFrame, a = r.latency.ack;
    console.log(`nodes ${n}: distinct frames/s ${r.rates.distinctFramesPerSecond} (per node ${(r.rates.distinctFramesPerSecond / n).toFixed(1)}),` +
                ` edit->frame p50 ${e.p50} p99 ${e.p99} ms, ack p50 ${a.p50} p99 ${a.p99} ms, errors ${r.errors.total}`);
  ' "$out/nodes-$n" "$n" || echo "nodes-$n: no result (see $out/nodes-$n.log)"
  cleanup
  sleep 1
done
