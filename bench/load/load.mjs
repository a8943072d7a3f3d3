#!/usr/bin/env node
// Load client for `flexistickers serve` (bench/load/README.md).
//
// WebSocket mode (default): N sessions × C clients per session; each session made over REST as an
// asset pipeline would (the demo's mug: mesh, photo, mask, sticker, 8 constraints); each client
// drags one constraint with move_constraint edits at R edits/s for a bounded time, open loop
// (edit k is due at t0 + k/R; every latency counts from that scheduled time). Reports edits, acks,
// frames, edit→frame and ack latency percentiles (HDR histograms), errors, early closes, ordering
// violations, server CPU and RSS; writes result.json and latency.svg.
//
// REST mode (--mode rest): K workers POST /v1/texture over a mix of meshes.
//
//   node bench/load/load.mjs --spawn build/flexistickers --sessions 4 --clients 1 --rate 20 --duration 60
//   node bench/load/load.mjs --mode rest --spawn build/flexistickers --concurrency 2 --requests 20
//   node bench/load/load.mjs --url http://127.0.0.1:8080 --pid $(pidof flexistickers) --bin build/flexistickers
//   node bench/load/load.mjs --smoke --spawn build/flexistickers      (the CTest check, ~3 s)
//
// Targets only 127.0.0.1 / [::1]; counts, rates and times are bounded; it stops by itself.

import {cpus, loadavg, release, totalmem} from 'node:os';
import {existsSync, mkdirSync, readFileSync, writeFileSync} from 'node:fs';
import {dirname, join, resolve} from 'node:path';
import {fileURLToPath} from 'node:url';
import {parseArgs} from 'node:util';

import {checkTarget} from './lib/server.mjs';  // no npm packages there

const here = dirname(fileURLToPath(import.meta.url));

/// Hard limits: whatever the options say, a run stays within these.
export const LIMITS = {
  durationSeconds: 600,    // one drag phase (WS) or one REST run
  totalSeconds: 900,       // the whole process, setup and drain included: a watchdog ends it
  sessions: 256,
  clientsPerSession: 64,
  clients: 1024,
  rate: 200,               // edits/s per client (the server's default --messages-per-second)
  requests: 10000,
  concurrency: 64,
  drainSeconds: 60,
};

const OPTIONS = {
  help: {type: 'boolean', short: 'h'},
  mode: {type: 'string', default: 'ws'},
  smoke: {type: 'boolean'},
  // The server: spawned (its PID known), or running at --url (then --pid for its CPU and RSS).
  spawn: {type: 'string'},
  'spawn-host': {type: 'string', default: '127.0.0.1'},
  renderer: {type: 'string', default: 'cpu'},
  'server-arg': {type: 'string', multiple: true, default: []},
  url: {type: 'string'},
  pid: {type: 'string'},
  bin: {type: 'string'},
  // WebSocket mode.
  scene: {type: 'string', default: 'mug'},
  'case-dir': {type: 'string'},
  sessions: {type: 'string', default: '1'},
  clients: {type: 'string', default: '1'},
  rate: {type: 'string'},
  duration: {type: 'string'},
  drain: {type: 'string', default: '5'},
  radius: {type: 'string', default: '12'},
  period: {type: 'string', default: '2'},
  'sticker-mode': {type: 'string', default: 'affine'},
  'settle-ms': {type: 'string', default: '1000'},
  'join-timeout': {type: 'string', default: '60'},
  'setup-concurrency': {type: 'string', default: '2'},
  'keep-sessions': {type: 'boolean'},
  // REST mode.
  requests: {type: 'string', default: '20'},
  concurrency: {type: 'string', default: '2'},
  meshes: {type: 'string', default: 'mug,cylinder'},
  'atlas-size': {type: 'string'},
  'texture-mode': {type: 'string'},
  'request-timeout': {type: 'string', default: '120'},
  // Both.
  'sample-ms': {type: 'string', default: '500'},
  out: {type: 'string'},
  label: {type: 'string'},
  'max-errors': {type: 'string', default: '0'},
  'fail-on-ordering': {type: 'boolean'},
  points: {type: 'boolean'},
  quiet: {type: 'boolean', short: 'q'},
};

const USAGE = `usage: node bench/load/load.mjs [--mode ws|rest] (--spawn BIN | --url http://127.0.0.1:PORT [--pid PID] --bin BIN) [options]

server:   --spawn BIN            start BIN serve --host 127.0.0.1 --port 0 --no-demo --data TMP --renderer R
          --renderer cpu|egl|auto (cpu)   --server-arg ARG (repeatable, appended)   --spawn-host 127.0.0.1|::1
          --url URL              a running server (127.0.0.1 or [::1] only)   --pid PID  its process, for CPU/RSS
          --bin BIN              the flexistickers binary that writes the demo cases (default: --spawn)
ws:       --sessions N (1)  --clients C per session (1)  --rate R edits/s per client (20)  --duration S (10)
          --drain S (5): wait for outstanding answers   --radius PX (12) --period S (2): the drag circle
          --scene mug|cylinder (mug)  --case-dir DIR (use these files)  --sticker-mode affine
          --settle-ms 1000  --join-timeout 60  --setup-concurrency 2  --keep-sessions (else deleted)
rest:     --requests N (20)  --concurrency K (2)  --meshes mug,cylinder  --duration S (60)  --rate R (open loop)
          --atlas-size N  --texture-mode M  --request-timeout S (120)
output:   --out DIR (bench/load/results/MODE-TIME)  --label TEXT  --points (latency points in the JSON)
exit:     --max-errors N (0): exit 1 with more errors   --fail-on-ordering: exit 1 on ordering violations
          --smoke: a ~3 s check (ws: 1 session × 2 clients × 5 edits/s; rest: 2 requests), exit 1 if it fails
limits:   ${Object.entries(LIMITS).map(([k, v]) => `${k} ${v}`).join(', ')}`;

function fail(msg, code = 2) {
  console.error(`load: ${msg}`);
  process.exit(code);
}

function num(opts, name, {min = -Infinity, max = Infinity, integer = false} = {}) {
  const raw = opts[name];
  const v = Number(raw);
  if (!Number.isFinite(v) || (integer && !Number.isInteger(v))) fail(`--${name}: expected ${integer ? 'an integer' : 'a number'}, got ${raw}`);
  if (v < min || v > max) fail(`--${name} ${v}: must be within [${min}, ${max}]`);
  return v;
}

function parseConfig(argv) {
  let parsed;
  try {
    parsed = parseArgs({args: argv, options: OPTIONS, allowPositionals: false, strict: true});
  } catch (e) {
    fail(`${e.message}\n${USAGE}`);
  }
  const o = parsed.values;
  if (o.help) {
    console.log(USAGE);
    process.exit(0);
  }
  if (!['ws', 'rest'].includes(o.mode)) fail(`--mode must be ws or rest (got ${o.mode})`);
  if (o.smoke) {
    // The CTest check: short, small, and nothing from the command line can make it long.
    Object.assign(o, o.mode === 'ws'
      ? {sessions: '1', clients: '2', rate: '5', duration: '3', drain: '5', 'settle-ms': '500'}
      : {requests: '2', concurrency: '1', duration: '60', meshes: 'mug,cylinder', 'atlas-size': o['atlas-size'] ?? '512'});
  }
  if (!o.spawn && !o.url) fail(`give --spawn BIN or --url URL\n${USAGE}`);
  if (o.spawn && o.url) fail('give --spawn or --url, not both');
  if (o.pid && o.spawn) fail('--pid is for --url (a spawned server\'s PID is known)');
  const cfg = {
    mode: o.mode,
    smoke: !!o.smoke,
    spawn: o.spawn ? resolve(o.spawn) : null,
    spawnHost: o['spawn-host'],
    renderer: o.renderer,
    serverArgs: o['server-arg'],
    url: o.url ? (() => {
      try {
        return checkTarget(o.url);
      } catch (e) {
        return fail(e.message);
      }
    })() : null,
    pid: o.pid ? num(o, 'pid', {min: 1, integer: true}) : null,
    bin: o.bin ? resolve(o.bin) : o.spawn ? resolve(o.spawn) : null,
    sampleMs: num(o, 'sample-ms', {min: 100, max: 10_000}),
    maxErrors: num(o, 'max-errors', {min: 0, integer: true}),
    failOnOrdering: !!o['fail-on-ordering'],
    out: o.out ?? null,
    label: o.label ?? null,
    includePoints: !!o.points,
    quiet: !!o.quiet,
  };
  if (!['cpu', 'egl', 'auto'].includes(cfg.renderer)) fail('--renderer must be cpu, egl or auto');
  if (cfg.mode === 'ws') {
    Object.assign(cfg, {
      sessions: num(o, 'sessions', {min: 1, max: LIMITS.sessions, integer: true}),
      clients: num(o, 'clients', {min: 1, max: LIMITS.clientsPerSession, integer: true}),
      rate: (o.rate ??= '20', num(o, 'rate', {min: 0.1, max: LIMITS.rate})),
      duration: (o.duration ??= '10', num(o, 'duration', {min: 1, max: LIMITS.durationSeconds})),
      drainSeconds: num(o, 'drain', {min: 0, max: LIMITS.drainSeconds}),
      radius: num(o, 'radius', {min: 0, max: 500}),
      periodSeconds: num(o, 'period', {min: 0.1, max: 3600}),
      scene: o.scene,
      caseDir: o['case-dir'] ? resolve(o['case-dir']) : null,
      stickerMode: o['sticker-mode'],
      settleMs: num(o, 'settle-ms', {min: 0, max: 30_000}),
      joinTimeoutSeconds: num(o, 'join-timeout', {min: 1, max: 300}),
      setupConcurrency: num(o, 'setup-concurrency', {min: 1, max: 16, integer: true}),
      keepSessions: !!o['keep-sessions'],
    });
    if (cfg.sessions * cfg.clients > LIMITS.clients) fail(`${cfg.sessions} × ${cfg.clients} clients: at most ${LIMITS.clients}`);
    if (!cfg.caseDir && !cfg.bin) fail('give --bin BIN (writes the demo case) or --case-dir DIR');
  } else {
    Object.assign(cfg, {
      requests: num(o, 'requests', {min: 1, max: LIMITS.requests, integer: true}),
      concurrency: num(o, 'concurrency', {min: 1, max: LIMITS.concurrency, integer: true}),
      duration: (o.duration ??= '60', num(o, 'duration', {min: 1, max: LIMITS.durationSeconds})),
      rate: o.rate ? num(o, 'rate', {min: 0.01, max: 1000}) : 0,
      meshes: o.meshes.split(',').map((s) => s.trim()).filter(Boolean),
      atlasSize: o['atlas-size'] ? num(o, 'atlas-size', {min: 16, max: 8192, integer: true}) : null,
      textureMode: o['texture-mode'] ?? null,
      requestTimeoutSeconds: num(o, 'request-timeout', {min: 1, max: 600}),
    });
    if (!cfg.meshes.length) fail('--meshes: at least one of mug, cylinder');
    if (!cfg.bin) fail('give --bin BIN (writes the demo cases)');
  }
  return cfg;
}

function stamp(d = new Date()) {
  const p = (n) => String(n).padStart(2, '0');
  return `${d.getFullYear()}${p(d.getMonth() + 1)}${p(d.getDate())}-${p(d.getHours())}${p(d.getMinutes())}${p(d.getSeconds())}`;
}

function machine() {
  const c = cpus();
  return {cpus: c.length, cpuModel: c[0]?.model?.trim() ?? 'unknown', loadavg: loadavg().map((x) => Math.round(x * 100) / 100),
          memGiB: Math.round((totalmem() / 2 ** 30) * 10) / 10, kernel: release(), node: process.version};
}

/// Milliseconds for people: 1 decimal below 100 ms, whole above.
const f = (x) => (x === null || x === undefined ? '?' : x >= 100 ? String(Math.round(x)) : String(Math.round(x * 10) / 10));

function wsLine(r) {
  const l = r.latency.editToFrame, s = r.resources.server ?? {};
  return `| ${r.config.sessions} × ${r.config.clients} × ${r.config.rate}/s, ${r.config.duration} s | ${r.rates.editsPerSecond} | ${f(l.p50)} | ${f(l.p90)} | ` +
         `${f(l.p99)} | ${f(l.p99_9)} | ${f(l.max)} | ${f(r.latency.ack.p50)} / ${f(r.latency.ack.p99)} | ${r.rates.distinctFramesPerSecond} | ` +
         `${s.cpuPercentMean ?? '?'} | ${s.rssMiBMax ?? '?'} | ${r.errors.total} | ${r.ordering.ackRevisionViolations} / ${r.ordering.stateRevisionViolations} |`;
}

function printWs(r, log) {
  const L = r.latency, s = r.resources.server ?? {};
  const p = (x) => `p50 ${f(x.p50)} p90 ${f(x.p90)} p99 ${f(x.p99)} p99.9 ${f(x.p99_9)} max ${f(x.max)} ms (n=${x.count})`;
  log(`edits: ${r.counts.scheduled} scheduled, ${r.counts.sent} sent (${r.rates.editsPerSecond}/s), ${r.counts.acks} acks, ` +
      `${r.counts.resolved} seen in a frame; frames: ${r.counts.frames} received (${r.counts.previews} previews, ${r.counts.fulls} full), ` +
      `${r.counts.distinctFrames} distinct (${r.rates.distinctFramesPerSecond}/s, ${r.rates.editsPerDistinctFrame} edits per frame)`);
  log(`edit → frame (from schedule): ${p(L.editToFrame)}`);
  log(`ack (from schedule):          ${p(L.ack)}`);
  log(`edit → frame (from send):     ${p(L.editToFrameFromSend)}`);
  log(`send lag (send − schedule):   ${p(L.sendLag)}`);
  log(`server paint (frame.seconds): ${p(L.serverPaint)}`);
  log(`ordering: ${r.ordering.ackRevisionViolations} ack revision, ${r.ordering.replySeqViolations} reply order, ` +
      `${r.ordering.stateRevisionViolations} state revision (${r.ordering.stateRevisionRepeats} repeated, ${r.ordering.stateRevisionBackwards} backwards) violations; ` +
      `${r.ordering.staleFrames} stale frames, ${r.ordering.statesMissed} states missed`);
  log(`errors: ${r.errors.total} (server ${JSON.stringify(r.errors.serverErrorsByStatus)}, early closes ${r.errors.earlyCloses}, unacked ${r.errors.unacked}, ` +
      `frameless ${r.errors.frameless}, protocol ${r.errors.protocolErrors}, socket ${r.errors.socketErrors})`);
  log(`server: CPU ${s.cpuPercentMean ?? '?'} % mean (max ${s.cpuPercentMax ?? '?'} %), RSS max ${s.rssMiBMax ?? '?'} MiB; load client CPU ${r.resources.client.cpuPercentMean} %; ` +
      `machine busy ${r.resources.machine.busyPercentMean} %, other processes ${r.resources.machine.otherPercentMean} %, ` +
      `steal ${r.resources.machine.stealPercentMean} % (100 = one core)`);
  log('| run | edits/s | p50 | p90 | p99 | p99.9 | max | ack p50 / p99 | frames/s | server CPU % | RSS MiB | errors | ack / state violations |');
  log(wsLine(r));
}

function printRest(r, log) {
  const l = r.latency.texture, s = r.resources.server ?? {};
  log(`REST: ${r.counts.ok} ok, ${r.counts.failed} failed, ${r.rates.requestsPerSecond} requests/s over ${r.rates.wallSeconds} s; statuses ${JSON.stringify(r.counts.statuses)}`);
  log(`POST /v1/texture: p50 ${f(l.p50)} p90 ${f(l.p90)} p99 ${f(l.p99)} max ${f(l.max)} ms (n=${l.count})`);
  for (const m of r.config.meshes) {
    const x = r.latency[`texture_${m}`];
    log(`  ${m} (${r.meshes[m].faces} faces): p50 ${f(x.p50)} p99 ${f(x.p99)} max ${f(x.max)} ms (n=${x.count})`);
  }
  log(`server: CPU ${s.cpuPercentMean ?? '?'} % mean (max ${s.cpuPercentMax ?? '?'} %), RSS max ${s.rssMiBMax ?? '?'} MiB; ` +
      `other processes ${r.resources.machine.otherPercentMean} %, steal ${r.resources.machine.stealPercentMean} % (100 = one core)`);
}

function smokeCheck(r, svgPath) {
  const problems = [];
  const isNum = (x) => typeof x === 'number' && Number.isFinite(x);
  if (!existsSync(svgPath) || !readFileSync(svgPath, 'utf8').includes('<svg')) problems.push('no SVG written');
  if (r.errors.total !== 0) problems.push(`${r.errors.total} errors: ${JSON.stringify(r.errors.log.slice(0, 5))}`);
  if (r.resources.server && !isNum(r.resources.server.cpuPercentMean)) problems.push('no server CPU samples');
  if (r.mode === 'ws') {
    if (!(r.counts.sent > 0)) problems.push('no edits sent');
    if (!(r.counts.acks > 0)) problems.push('no acks');
    if (!(r.counts.frames > 0)) problems.push('no frames');
    for (const k of ['p50', 'p90', 'p99', 'p99_9', 'max'])
      if (!isNum(r.latency.editToFrame[k]) || !isNum(r.latency.ack[k])) problems.push(`latency ${k} missing`);
    if (!r.perSecond.length) problems.push('no per-second series');
  } else {
    if (r.counts.ok !== r.config.requests) problems.push(`${r.counts.ok} of ${r.config.requests} requests succeeded`);
    for (const k of ['p50', 'p90', 'p99', 'p99_9', 'max']) if (!isNum(r.latency.texture[k])) problems.push(`latency ${k} missing`);
  }
  return problems;
}

async function main() {
  const cfg = parseConfig(process.argv.slice(2));
  const log = (s) => cfg.quiet || console.log(s);
  // The npm packages (npm ci --prefix bench/load): without them the smoke test skips (77).
  try {
    await import('ws');
    await import('hdr-histogram-js');
  } catch {
    console.error(`load: the npm packages are missing: npm ci --prefix ${here}`);
    process.exit(cfg.smoke ? 77 : 2);
  }
  const {spawnServer} = await import('./lib/server.mjs');
  const {generateCase, readCase} = await import('./lib/scene.mjs');
  const {runWs} = await import('./lib/ws_run.mjs');
  const {runRest} = await import('./lib/rest_run.mjs');
  const {wsChart, restChart} = await import('./lib/plot.mjs');

  const outDir = resolve(cfg.out ?? join(here, 'results', `${cfg.mode}-${stamp()}`));
  let server = null;
  const cases = [];
  const cleanup = async () => {
    for (const c of cases) c.cleanup?.();
    if (server) await server.stop();
  };
  // Watchdog: the whole run, setup and drain included, stays bounded.
  const budget = Math.min(LIMITS.totalSeconds, 180 + cfg.duration + (cfg.drainSeconds ?? 0) + (cfg.mode === 'ws' ? cfg.sessions * 5 : 0));
  const watchdog = setTimeout(async () => {
    console.error(`load: still running after ${budget} s: stopping`);
    await cleanup();
    process.exit(3);
  }, budget * 1000);
  for (const sig of ['SIGINT', 'SIGTERM'])
    process.on(sig, async () => {
      console.error(`load: ${sig}: stopping`);
      await cleanup();
      process.exit(130);
    });

  let code = 0;
  try {
    let base;
    let pid = cfg.pid;
    if (cfg.spawn) {
      const extra = [...cfg.serverArgs];
      if (cfg.mode === 'ws' && cfg.sessions * cfg.clients > 120 && !extra.some((a) => a.startsWith('--max-websockets-per-address')))
        extra.push('--max-websockets-per-address', String(cfg.sessions * cfg.clients + 8));
      if (cfg.mode === 'ws' && cfg.sessions > 60 && !extra.some((a) => a.startsWith('--max-sessions'))) extra.push('--max-sessions', String(cfg.sessions + 4));
      server = await spawnServer(cfg.spawn, {host: cfg.spawnHost, renderer: cfg.renderer, extraArgs: extra});
      base = server.base;
      pid = server.pid;
      log(`server: ${cfg.spawn} ${server.args.join(' ')} → ${base} (pid ${pid})`);
    } else {
      base = checkTarget(cfg.url);
      const h = await fetch(`${base}/healthz`, {signal: AbortSignal.timeout(5000)}).catch((e) => fail(`${base}/healthz: ${e.message}`));
      if (!h.ok) fail(`${base}/healthz: HTTP ${h.status}`);
    }
    const startedAt = new Date().toISOString();
    const common = {
      tool: 'bench/load/load.mjs',
      label: cfg.label,
      startedAt,
      machine: machine(),
      server: {base, pid, spawned: !!cfg.spawn, binary: cfg.spawn, args: server?.args ?? null, renderer: cfg.spawn ? cfg.renderer : null},
    };
    let result, svg;
    if (cfg.mode === 'ws') {
      const scenario = cfg.caseDir ? readCase(cfg.caseDir, cfg.scene) : generateCase(cfg.bin, cfg.scene);
      cases.push(scenario);
      log(`case: ${scenario.name}, ${scenario.faces} faces, ${scenario.constraints.constraints.length} constraints${scenario.mask ? ', mask' : ''}`);
      const r = await runWs(cfg, {base, pid, scenario, log});
      result = {...common, config: configOut(cfg, {scene: scenario.name, faces: scenario.faces, constraints: scenario.constraints.constraints.length}), ...r};
      svg = wsChart(result);
    } else {
      const scenarios = cfg.meshes.map((m) => {
        const c = generateCase(cfg.bin, m);
        cases.push(c);
        return c;
      });
      const r = await runRest(cfg, {base, pid, scenarios, log});
      result = {...common, config: configOut(cfg, {faces: Object.fromEntries(scenarios.map((c) => [c.name, c.faces]))}), ...r};
      svg = restChart(result);
    }
    if (server && !server.running) {
      result.errors.total++;
      result.errors.serverExited = await server.exited;
      result.errors.serverStderr = server.stderrTail();
    }
    mkdirSync(outDir, {recursive: true});
    const svgPath = join(outDir, 'latency.svg');
    const jsonPath = join(outDir, 'result.json');
    writeFileSync(svgPath, svg);
    const points = result.points;
    if (!cfg.includePoints) delete result.points;
    result.files = {json: jsonPath, svg: svgPath};
    writeFileSync(jsonPath, `${JSON.stringify(result, null, 1)}\n`);
    result.points = points;
    (cfg.mode === 'ws' ? printWs : printRest)(result, log);
    log(`wrote ${jsonPath} and ${svgPath}`);

    if (cfg.smoke) {
      const problems = smokeCheck(JSON.parse(readFileSync(jsonPath, 'utf8')), svgPath);
      if (problems.length) {
        console.error(`load: smoke check failed:\n  ${problems.join('\n  ')}`);
        code = 1;
      } else {
        log('smoke check passed');
      }
    }
    if (result.errors.total > cfg.maxErrors) {
      console.error(`load: ${result.errors.total} errors (more than --max-errors ${cfg.maxErrors})`);
      code = 1;
    }
    if (cfg.failOnOrdering && result.ordering?.total > 0) {
      console.error(`load: ${result.ordering.total} ordering violations (--fail-on-ordering)`);
      code = 1;
    }
  } catch (e) {
    console.error(`load: ${process.env.LOAD_DEBUG ? e.stack : e.message}`);
    if (server) console.error(`server stderr:\n${server.stderrTail()}`);
    code = 1;
  } finally {
    clearTimeout(watchdog);
    await cleanup();
  }
  process.exit(code);
}

function configOut(cfg, extra) {
  const c = {...cfg};
  for (const k of ['quiet', 'includePoints']) delete c[k];
  return {...c, ...extra};
}

await main();
