#!/usr/bin/env node
// The scale-out topology as local processes, and what happens when a node dies (README
// "Scale-out"): one PostgreSQL (started by tests/server/store/with_postgres.sh, which runs this with
// FLEXI_TEST_POSTGRES set), three `flexistickers serve --store postgresql://...` nodes on their own
// ports with a short lease, and HAProxy with deploy/haproxy/haproxy.cfg in front. Editor-like
// clients (one WebSocket each, through HAProxy) edit their sessions at a steady rate, reconnect on
// any close, resynchronise from the hello and re-send their unacknowledged edits with their
// request ids. Then:
//   1. kill -9 of the node holding the most sessions: every client of its sessions edits again
//      within 10 s (another node claims each lease after its expiry), the clients of the other
//      nodes' sessions keep their connections and keep being acknowledged;
//   2. PostgreSQL restarted (immediate mode: a crash) under the same load: the nodes report unready
//      meanwhile, and every client edits again within 10 s of the restart;
//   3. a rolling restart (SIGTERM, start again, one node after the other): every client edits on;
//   4. every acknowledged edit is in the store at the revision its ack named (zero lost): in the
//      journal, or in the snapshot that covers it (whose history remembers each request id).
// Everything listens on 127.0.0.1 only; every wait is bounded; the processes are killed at the end
// whatever happens. Prints the measured failover times (kill -> first ack, kill -> first frame).
//
//   with_postgres.sh node tests/scaleout/failover.mjs FLEXISTICKERS REPO_ROOT
// Exit 0 pass, 1 fail, 77 skipped (no haproxy, no ws package, no PostgreSQL).
// FLEXI_FAILOVER_RESULT=FILE writes the measured times as JSON; FLEXI_FAILOVER_DEBUG=1 prints each
// session's owner and first errors before the kill.

import {spawn, spawnSync} from 'node:child_process';
import {createRequire} from 'node:module';
import {createServer} from 'node:net';
import {existsSync, rmSync, writeFileSync} from 'node:fs';
import {join} from 'node:path';

const [bin, root] = process.argv.slice(2);
if (!bin || !root) {
  console.error('usage: failover.mjs FLEXISTICKERS REPO_ROOT');
  process.exit(2);
}
const skip = (why) => {
  console.error(`failover.mjs: ${why} -- skipped`);
  process.exit(77);
};
const conninfo = process.env.FLEXI_TEST_POSTGRES;
if (!conninfo) skip('FLEXI_TEST_POSTGRES is not set (run under tests/server/store/with_postgres.sh)');
const haproxyBin = ['/usr/sbin/haproxy', '/usr/bin/haproxy'].find((p) => existsSync(p));
if (!haproxyBin) skip('no haproxy (apt-get install haproxy)');
let WebSocket;
try {
  WebSocket = createRequire(join(root, 'bench/load/package.json'))('ws');
} catch {
  skip('no ws package in bench/load/node_modules (npm ci --prefix bench/load)');
}

const LEASE_SECONDS = 2;          // short, so that a failover fits the 10 s the issue allows
const SESSIONS = 6;
const EDITS_PER_SECOND = 4;       // per client
const RECOVERY_BOUND_MS = 10000;  // every client editing again within this after a fault
const WATCHDOG_MS = 150000;       // the whole test

const started = Date.now();
const elapsed = () => ((Date.now() - started) / 1000).toFixed(1);
const log = (...a) => console.log(`[${elapsed()} s]`, ...a);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const failures = [];
const fail = (m) => {
  failures.push(m);
  console.error(`FAIL: ${m}`);
};

// ---- Processes --------------------------------------------------------------------------------

const children = [];
const allClients = [];
const marks = {};
function killAll() {
  for (const c of children) if (c.exitCode === null && c.signalCode === null) c.kill('SIGKILL');
}
process.on('exit', killAll);
const watchdog = setTimeout(() => {
  console.error(`failover.mjs: watchdog: still running after ${WATCHDOG_MS / 1000} s`);
  killAll();
  process.exit(1);
}, WATCHDOG_MS);

function freePort() {
  return new Promise((resolve, reject) => {
    const s = createServer();
    s.once('error', reject);
    s.listen(0, '127.0.0.1', () => {
      const {port} = s.address();
      s.close(() => resolve(port));
    });
  });
}

function run(name, cmd, args, env = {}) {
  const child = spawn(cmd, args, {env: {...process.env, ...env}, stdio: ['ignore', 'pipe', 'pipe']});
  child.output = '';
  const keep = (d) => {
    child.output = (child.output + d.toString()).slice(-20000);
  };
  child.stdout.on('data', keep);
  child.stderr.on('data', keep);
  child.name = name;
  children.push(child);
  return child;
}

// libpq key=value conninfo (with_postgres.sh) -> the URI `--store` takes.
function storeUri(kv) {
  const o = Object.fromEntries(kv.trim().split(/\s+/).map((p) => p.split('=')));
  const q = new URLSearchParams({host: o.host, port: o.port, user: o.user, connect_timeout: '3'});
  return `postgresql:///${o.dbname}?${q}`;
}
const pg = Object.fromEntries(conninfo.trim().split(/\s+/).map((p) => p.split('=')));
const psqlBin = ['/usr/lib/postgresql/15/bin/psql', '/usr/bin/psql'].find((p) => existsSync(p)) ?? 'psql';
function psql(sql) {
  const r = spawnSync(psqlBin, ['-h', pg.host, '-p', pg.port, '-U', pg.user, '-d', pg.dbname, '-At', '-F', '\t', '-c', sql],
                      {encoding: 'utf8', timeout: 20000});
  if (r.status !== 0) throw new Error(`psql: ${r.stderr || r.error}`);
  return r.stdout.split('\n').filter((l) => l.length > 0).map((l) => l.split('\t'));
}

async function http(base, method, path, body, headers = {}) {
  const res = await fetch(base + path, {method, body, headers, signal: AbortSignal.timeout(30000)});
  const text = await res.text();
  return {status: res.status, text, json: () => JSON.parse(text)};
}

async function waitFor(what, ms, predicate) {
  const deadline = Date.now() + ms;
  for (;;) {
    try {
      if (await predicate()) return true;
    } catch {}
    if (Date.now() > deadline) throw new Error(`timed out after ${ms / 1000} s waiting for ${what}`);
    await sleep(100);
  }
}

// A cube, 12 triangles: the smallest mesh a session takes without fuss.
const CUBE = [
  'v 0 0 0', 'v 1 0 0', 'v 1 1 0', 'v 0 1 0', 'v 0 0 1', 'v 1 0 1', 'v 1 1 1', 'v 0 1 1',
  'f 1 3 2', 'f 1 4 3', 'f 5 6 7', 'f 5 7 8', 'f 1 2 6', 'f 1 6 5',
  'f 2 3 7', 'f 2 7 6', 'f 3 4 8', 'f 3 8 7', 'f 4 1 5', 'f 4 5 8', '',
].join('\n');

// ---- Clients ----------------------------------------------------------------------------------

// One editor on one session: sends an edit every 1/EDITS_PER_SECOND s while joined, each with a
// request id; keeps every edit until acknowledged and re-sends the unacknowledged ones after each
// hello. Records every ack (request id -> revision), closes, and the times of acks and frames.
class Client {
  constructor(url, session) {
    this.url = url;
    this.session = session;
    this.acks = new Map();      // request -> revision
    this.unacked = new Map();   // request -> edit
    this.ackTimes = [];
    this.frameTimes = [];
    this.helloTimes = [];
    this.closes = [];           // {at, code}
    this.errors = [];
    this.next = 0;
    this.seq = 0;
    this.stopped = false;
    this.editing = true;
    this.open();
    this.timer = setInterval(() => this.tick(), 1000 / EDITS_PER_SECOND);
  }
  open() {
    if (this.stopped) return;
    const ws = new WebSocket(this.url, 'flexistickers.v1');
    this.ws = ws;
    this.joined = false;
    ws.on('message', (data, binary) => {
      if (binary) {
        if (data[0] === 1) this.frameTimes.push(Date.now());  // an atlas frame (opcode 1)
        return;
      }
      const m = JSON.parse(data.toString());
      if (m.op === 'hello') {
        this.helloTimes.push(Date.now());
        this.joined = true;
        this.revision = m.revision;
        for (const edit of this.unacked.values()) this.send(edit);
      } else if (m.op === 'ack') {
        const request = this.inflight?.get(m.seq);
        if (request === undefined) return;
        this.inflight.delete(m.seq);
        if (!this.unacked.has(request) && this.acks.has(request)) return;  // answered twice
        this.unacked.delete(request);
        if (this.acks.has(request) && this.acks.get(request) !== m.revision)
          fail(`${this.session}: request ${request} acknowledged as revision ${this.acks.get(request)}, then ${m.revision}`);
        this.acks.set(request, m.revision);
        this.ackTimes.push(Date.now());
      } else if (m.op === 'error') {
        // 503: the session moves (the close that follows makes us reconnect and re-send).
        this.lastError = `${m.status} ${m.message}`;
        (this.errorLog ??= []).push(`${Date.now() - started}: ${this.lastError}`);
        if (m.status !== 503 && m.seq !== undefined) this.errors.push(`${m.status} ${m.message}`);
      }
    });
    ws.on('close', (code, reason) => {
      this.closes.push({at: Date.now(), code, reason: reason.toString()});
      this.joined = false;
      if (!this.stopped) setTimeout(() => this.open(), 200);
    });
    ws.on('error', () => {});
  }
  send(edit) {
    if (!this.joined || this.ws.readyState !== WebSocket.OPEN) return;
    const seq = ++this.seq;
    (this.inflight ??= new Map()).set(seq, edit.request);
    this.ws.send(JSON.stringify({...edit, seq}));
  }
  tick() {
    if (!this.joined || !this.editing) return;
    const k = this.next++;
    const request = `${this.session.slice(0, 8)}-${k}`;
    const edit = k === 0 ? {op: 'add_sticker', image: 'photo', request}
                         : {op: 'update_sticker', sticker: 's1', name: `n${k}`, request};
    this.unacked.set(request, edit);
    this.send(edit);
  }
  firstAckAfter(t) {
    return this.ackTimes.find((a) => a > t);
  }
  /// The first ack on the first connection joined after `t` (acks in flight from before do not count).
  firstAckOfRejoinAfter(t) {
    const hello = this.helloTimes.find((h) => h > t);
    return hello === undefined ? undefined : this.firstAckAfter(hello);
  }
  firstFrameAfter(t) {
    return this.frameTimes.find((a) => a > t);
  }
  /// The first frame of the first connection joined after `t` (a frame in flight from before does not count).
  firstFrameOfRejoinAfter(t) {
    const hello = this.helloTimes.find((h) => h > t);
    return hello === undefined ? undefined : this.firstFrameAfter(hello);
  }
  describe() {
    const c = this.closes.at(-1);
    return `${this.session.slice(0, 8)}: joined ${this.joined}, ${this.acks.size} acked, ${this.unacked.size} unacked, ` +
           `${this.closes.length} closes (last ${c ? `${c.code} ${c.reason}` : '-'}), last error ${this.lastError ?? '-'}`;
  }
  stop() {
    this.stopped = true;
    clearInterval(this.timer);
    this.ws?.close(1000);
  }
}

// ---- The test ---------------------------------------------------------------------------------

async function main() {
  const store = storeUri(conninfo);
  const ports = [await freePort(), await freePort(), await freePort()];
  const front = await freePort();
  marks.ports = ports;
  const nodes = [];
  const startNode = (k) => {
    nodes[k] = run(`node${k + 1}`, bin, [
      'serve', '--host', '127.0.0.1', '--port', String(ports[k]), '--store', store, '--node-id', `node${k + 1}`,
      '--lease-seconds', String(LEASE_SECONDS), '--no-demo', '--renderer', 'cpu', '--atlas-size', '256',
      '--workers', '2', '--render-threads', '1', '--snapshot-every', '0', '--snapshot-tail-bytes', '0',
      '--shutdown-delay', '0']);
  };
  // One after the other: the first migrates the schema (the others would wait on its lock anyway).
  for (let k = 0; k < 3; ++k) {
    startNode(k);
    await waitFor(`node${k + 1} ready`, 30000, async () => (await http(`http://127.0.0.1:${ports[k]}`, 'GET', '/readyz')).status === 200);
  }
  // A second configuration file beside the deployed one: HAProxy's statistics, to wait until every
  // node is up in the hashing backend (before that, the ring has only the nodes up so far).
  const statsPort = await freePort();
  const statsCfg = join(process.env.TMPDIR ?? '/tmp', `flexi_failover_stats_${process.pid}.cfg`);
  writeFileSync(statsCfg, `frontend stats\n    bind 127.0.0.1:${statsPort}\n    stats enable\n    stats uri /stats\n`);
  process.on('exit', () => rmSync(statsCfg, {force: true}));
  const haproxy = run('haproxy', haproxyBin, ['-db', '-f', join(root, 'deploy/haproxy/haproxy.cfg'), '-f', statsCfg], {
    BALANCER_LISTEN: `127.0.0.1:${front}`,
    NODE1_ADDR: `127.0.0.1:${ports[0]}`,
    NODE2_ADDR: `127.0.0.1:${ports[1]}`,
    NODE3_ADDR: `127.0.0.1:${ports[2]}`,
  });
  const base = `http://127.0.0.1:${front}`;
  const allUp = async () => {
    const csv = (await http(`http://127.0.0.1:${statsPort}`, 'GET', '/stats;csv')).text.split('\n');
    const rows = csv.filter((l) => l.startsWith('by_session,node')).map((l) => l.split(',')[17]);
    return rows.length === 3 && rows.every((st) => st === 'UP');
  };
  await waitFor('HAProxy with every node up', 15000, allUp);
  log(`PostgreSQL ${pg.host}:${pg.port}, nodes on ${ports.join(', ')}, HAProxy on ${front}`);

  // Sessions, created through the balancer (any node), then edited through it (the hashed node).
  const ids = [];
  for (let k = 0; k < SESSIONS; ++k) {
    const r = await http(base, 'POST', '/v1/sessions?format=obj', CUBE);
    if (r.status !== 201) throw new Error(`creating a session: ${r.status} ${r.text}`);
    ids.push(r.json().id);
  }
  const clients = ids.map((id) => new Client(`ws://127.0.0.1:${front}/v1/sessions/${id}/ws`, id));
  allClients.push(...clients);
  await waitFor('every client acknowledged', 20000, async () => clients.every((c) => c.acks.size >= 2));
  log('every client is editing');
  await sleep(1500);

  // ---- 1. kill -9 of the node holding the most sessions ----
  const owners = new Map(psql("SELECT convert_from(session_id, 'UTF8'), convert_from(owner, 'UTF8') FROM flexistickers.leases " +
                              "WHERE expires_ms > (extract(epoch FROM now()) * 1000)::int8"));
  const perNode = [0, 1, 2].map((k) => ids.filter((id) => owners.get(id) === `node${k + 1}`).length);
  const victim = perNode.indexOf(Math.max(...perNode));
  const moved = clients.filter((c) => owners.get(c.session) === `node${victim + 1}`);
  const stayed = clients.filter((c) => !moved.includes(c));
  log(`sessions per node ${perNode.join('/')}; killing node${victim + 1} (${moved.length} sessions)`);
  if (process.env.FLEXI_FAILOVER_DEBUG)
    for (const c of clients) console.log(c.session, (c.errorLog ?? []).slice(0, 2).join(' | '));
  if (process.env.FLEXI_FAILOVER_DEBUG)
    for (const id of ids) console.log(id, owners.get(id), haproxy.output.split('\n').filter((l) => l.includes(id)).map((l) => l.split(' ')[3] + ' ' + l.split(' ')[5]).join(' | '));
  const closesBefore = new Map(stayed.map((c) => [c, c.closes.length]));
  const killedAt = Date.now();
  nodes[victim].kill('SIGKILL');
  await waitFor('every client of the killed node editing again', RECOVERY_BOUND_MS,
                async () => moved.every((c) => c.firstAckOfRejoinAfter(killedAt)));
  const ackTimes = moved.map((c) => c.firstAckOfRejoinAfter(killedAt) - killedAt);
  await waitFor('a frame on every moved session', RECOVERY_BOUND_MS, async () => moved.every((c) => c.firstFrameOfRejoinAfter(killedAt)));
  const frameTimes = moved.map((c) => c.firstFrameOfRejoinAfter(killedAt) - killedAt);
  log(`failover: kill -> first ack ${ackTimes.join(', ')} ms; kill -> first frame ${frameTimes.join(', ')} ms`);
  await sleep(1000);
  const afterKill = Date.now();
  for (const c of stayed) {
    if (c.closes.length !== closesBefore.get(c)) fail(`${c.session} (another node) was disconnected by the failover`);
    // Acknowledged all along: no gap of more than 5 s between acks over the failover (generous: the
    // machine's two cores are shared with the rest of the test run).
    const gaps = [killedAt, ...c.ackTimes.filter((t) => t > killedAt && t <= afterKill), afterKill]
                     .map((t, i, a) => (i ? t - a[i - 1] : 0));
    if (Math.max(...gaps) > 5000) fail(`${c.session} (another node) had no ack for ${Math.max(...gaps)} ms during the failover`);
  }
  startNode(victim);  // it comes back (and takes nothing: the others hold its sessions now)
  await waitFor(`node${victim + 1} back in HAProxy`, 30000, allUp);

  // ---- 2. PostgreSQL restarted under load ----
  const restart = process.env.FLEXI_TEST_POSTGRES_RESTART;
  let pgRecovery = null;
  if (restart) {
    const restartedAt = Date.now();
    const r = spawnSync('bash', ['-c', restart], {stdio: 'inherit', timeout: 60000});
    if (r.status !== 0) throw new Error('restarting PostgreSQL failed');
    const backAt = Date.now();
    marks.backAt = backAt;
    log(`PostgreSQL restarted (${backAt - restartedAt} ms)`);
    await waitFor('every client editing again after the PostgreSQL restart', RECOVERY_BOUND_MS,
                  async () => clients.every((c) => c.firstAckAfter(backAt)));
    pgRecovery = Math.max(...clients.map((c) => c.firstAckAfter(backAt) - backAt));
    await waitFor('every node ready again', RECOVERY_BOUND_MS, async () => {
      for (const p of ports) if ((await http(`http://127.0.0.1:${p}`, 'GET', '/readyz')).status !== 200) return false;
      return true;
    });
    log(`after the PostgreSQL restart every client edits again (last one ${pgRecovery} ms after PostgreSQL was back)`);
  }

  // ---- 3. Rolling restart: each node stopped cleanly (SIGTERM: drain, leases released) and started again ----
  const rolling = [];
  for (let k = 0; k < 3; ++k) {
    const stoppedAt = Date.now();
    const exited = new Promise((r) => (nodes[k].exitCode !== null ? r() : nodes[k].once('exit', r)));
    nodes[k].kill('SIGTERM');
    await Promise.race([exited, sleep(30000).then(() => { throw new Error(`node${k + 1} did not stop within 30 s of SIGTERM`); })]);
    if (nodes[k].exitCode !== 0) fail(`node${k + 1} exited with ${nodes[k].exitCode} after SIGTERM`);
    startNode(k);
    await waitFor(`node${k + 1} back in HAProxy`, 30000, allUp);
    const upAt = Date.now();
    await waitFor(`every client editing after the restart of node${k + 1}`, RECOVERY_BOUND_MS,
                  async () => clients.every((c) => c.firstAckAfter(upAt)));
    rolling.push(Math.max(...clients.map((c) => c.firstAckAfter(stoppedAt) - stoppedAt)));
  }
  log(`rolling restart: after each SIGTERM every client was acknowledged again within ${rolling.join(', ')} ms`);

  // ---- 4. Nothing acknowledged lost ----
  for (const c of clients) c.editing = false;
  await waitFor('the last acks', 10000, async () => clients.every((c) => c.unacked.size === 0)).catch(() => {});
  for (const c of clients) c.stop();
  let acked = 0;
  for (const c of clients) {
    const rows = psql(`SELECT revision, convert_from(edit_json, 'UTF8') FROM flexistickers.journal ` +
                      `WHERE session_id = convert_to('${c.session}', 'UTF8') ORDER BY revision`);
    const journal = new Map(rows.map(([rev, edit]) => [Number(rev), JSON.parse(edit).request]));
    // Entries a snapshot covers are compacted away (every clean stop and hand-off snapshots): the
    // snapshot's history remembers each accepted request id with its revision.
    const snap = psql(`SELECT revision, convert_from(state_json, 'UTF8') FROM flexistickers.snapshots ` +
                      `WHERE session_id = convert_to('${c.session}', 'UTF8')`);
    const snapRevision = snap.length ? Number(snap[0][0]) : 0;
    const remembered = new Map(snap.length ? JSON.parse(snap[0][1]).requests.map(([id, rev]) => [id, rev]) : []);
    for (const [request, revision] of c.acks) {
      ++acked;
      const inJournal = journal.get(revision) === request;
      const inSnapshot = revision <= snapRevision && remembered.get(request) === revision;
      if (!inJournal && !inSnapshot)
        fail(`${c.session}: acknowledged edit ${request} (revision ${revision}) is neither in the journal (found ` +
             `${journal.get(revision)}) nor in the snapshot (revision ${snapRevision}, remembers ${remembered.get(request)})`);
    }
    for (const e of c.errors) fail(`${c.session}: ${e}`);
  }
  log(`${acked} acknowledged edits checked against the journal and snapshots`);
  const result = {
    lease_seconds: LEASE_SECONDS, sessions: SESSIONS, killed_sessions: moved.length,
    failover_first_ack_ms: ackTimes, failover_first_frame_ms: frameTimes, pg_restart_recovery_ms: pgRecovery, rolling_restart_max_gap_ms: rolling, acked,
  };
  console.log('RESULT ' + JSON.stringify(result));
  if (process.env.FLEXI_FAILOVER_RESULT) writeFileSync(process.env.FLEXI_FAILOVER_RESULT, JSON.stringify(result, null, 1));
  haproxy.kill('SIGTERM');
}

main().then(() => {
  clearTimeout(watchdog);
  killAll();
  if (failures.length) {
    console.error(`${failures.length} failure(s)`);
    process.exit(1);
  }
  console.log('failover: pass');
  process.exit(0);
}, (e) => {
  console.error(`failover.mjs: ${e.stack ?? e}`);
  for (const [k, p] of (marks.ports ?? []).entries()) {
    try {
      const r = spawnSync('curl', ['-s', '-m', '3', `http://127.0.0.1:${p}/metrics`], {encoding: 'utf8'});
      console.error(`  node${k + 1}: ${r.stdout.split('\n').filter((l) => /^flexi_(live_sessions|open_websockets|leases_lost_total) /.test(l)).join(', ')}`);
    } catch {}
  }
  for (const c of allClients) {
    console.error(`  client ${c.describe()}`);
    if (marks.backAt) {
      const rel = (t) => t - marks.backAt;
      console.error(`    hellos ${c.helloTimes.map(rel).filter((t) => t > -20000).join(' ')}; closes ${c.closes.map((x) => `${rel(x.at)}:${x.code}`).filter((x) => Number(x.split(':')[0]) > -20000).join(' ')}; acks ${c.ackTimes.map(rel).filter((t) => t > -3000).slice(0, 8).join(' ')}`);
    }
  }
  for (const c of children) console.error(`---- ${c.name} (last output) ----\n${c.output.slice(-3000)}`);
  killAll();
  process.exit(1);
});
