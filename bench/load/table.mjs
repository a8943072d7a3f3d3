#!/usr/bin/env node
// The measured table of bench/load/README.md: runs load.mjs for each configuration, `--repeats`
// times (configurations interleaved, so that a burst of load from elsewhere on a shared machine
// does not land on one configuration only), and prints the medians as a Markdown table.
//
//   node bench/load/table.mjs --spawn build/flexistickers [--repeats 3] [--duration 60] [--out DIR]
//                             [--only ws1,ws4,ws8,collab8,rest]
//   node bench/load/table.mjs --from DIR[,DIR...]     (the table again from earlier runs' results)
//
// Besides the medians it prints each configuration's quietest run: the one in which other
// processes (the machine's busy time less the server's and the load client's) used the least CPU.
// Each run is a fresh server (--spawn), so that runs do not share warm state. Bounded: at most
// 5 repeats × 5 configurations, each run bounded by load.mjs's own limits.

import {spawnSync} from 'node:child_process';
import {mkdirSync, readFileSync, readdirSync, writeFileSync, existsSync} from 'node:fs';
import {dirname, join, resolve} from 'node:path';
import {fileURLToPath} from 'node:url';
import {parseArgs} from 'node:util';

const here = dirname(fileURLToPath(import.meta.url));
const {values: o} = parseArgs({options: {
  spawn: {type: 'string'}, repeats: {type: 'string', default: '3'}, duration: {type: 'string', default: '60'},
  out: {type: 'string'}, only: {type: 'string'}, renderer: {type: 'string', default: 'cpu'},
  'rest-requests': {type: 'string', default: '20'}, from: {type: 'string'},
}});
if (!o.spawn && !o.from) {
  console.error('usage: node bench/load/table.mjs --spawn BIN [--repeats 3] [--duration 60] [--out DIR] [--only ws1,ws4,ws8,collab8,rest]\n' +
                '       node bench/load/table.mjs --from DIR[,DIR...]');
  process.exit(2);
}
const repeats = Math.max(1, Math.min(5, Number(o.repeats) || 1));
const duration = Math.max(1, Math.min(600, Number(o.duration) || 60));
const fromDirs = o.from ? o.from.split(',').map((d) => resolve(d)) : [];
const out = resolve(o.out ?? fromDirs[0] ?? join(here, 'results', `table-${new Date().toISOString().replace(/[:.]/g, '-')}`));

const CONFIGS = [
  {name: 'ws1', label: '1 session × 1 client × 20 edits/s', args: ['--sessions', '1', '--clients', '1', '--rate', '20']},
  {name: 'ws4', label: '4 sessions × 1 client × 20 edits/s', args: ['--sessions', '4', '--clients', '1', '--rate', '20']},
  {name: 'ws8', label: '8 sessions × 1 client × 20 edits/s', args: ['--sessions', '8', '--clients', '1', '--rate', '20']},
  {name: 'collab8', label: '1 session × 8 collaborators × 10 edits/s', args: ['--sessions', '1', '--clients', '8', '--rate', '10']},
  {name: 'rest', label: `REST POST /v1/texture, K = 2, ${o['rest-requests']} requests (mug + cylinder)`, rest: true,
   args: ['--mode', 'rest', '--concurrency', '2', '--requests', o['rest-requests']]},
].filter((c) => !o.only || o.only.split(',').includes(c.name));

const runs = Object.fromEntries(CONFIGS.map((c) => [c.name, []]));
for (const dir of fromDirs)
  for (const c of CONFIGS) {
    if (!existsSync(join(dir, c.name))) continue;
    for (const run of readdirSync(join(dir, c.name)).sort()) {
      const file = join(dir, c.name, run, 'result.json');
      if (existsSync(file)) runs[c.name].push(JSON.parse(readFileSync(file, 'utf8')));
    }
  }
for (let r = 0; r < (fromDirs.length ? 0 : repeats); r++) {
  for (const c of CONFIGS) {
    const dir = join(out, c.name, `run${r + 1}`);
    mkdirSync(dir, {recursive: true});
    const args = [join(here, 'load.mjs'), '--spawn', o.spawn, '--renderer', o.renderer, '--out', dir, '--label', `${c.name} run ${r + 1}`,
                  '--max-errors', '1000000', ...c.args, ...(c.rest ? [] : ['--duration', String(duration)])];
    const t = Date.now();
    const p = spawnSync(process.execPath, args, {encoding: 'utf8', timeout: (duration + 300) * 1000});
    writeFileSync(join(dir, 'stdout.txt'), `${p.stdout ?? ''}\n${p.stderr ?? ''}`);
    const file = join(dir, 'result.json');
    if (!existsSync(file)) {
      console.error(`${c.name} run ${r + 1}: no result (exit ${p.status}): ${(p.stderr ?? '').slice(-500)}`);
      continue;
    }
    runs[c.name].push(JSON.parse(readFileSync(file, 'utf8')));
    console.error(`${c.name} run ${r + 1}: done in ${Math.round((Date.now() - t) / 1000)} s (exit ${p.status})`);
  }
}

const median = (xs) => {
  const v = xs.filter((x) => typeof x === 'number' && Number.isFinite(x)).sort((a, b) => a - b);
  if (!v.length) return null;
  const m = Math.floor(v.length / 2);
  return v.length % 2 ? v[m] : (v[m - 1] + v[m]) / 2;
};
const f = (x) => (x === null || x === undefined ? '?' : x >= 100 ? String(Math.round(x)) : String(Math.round(x * 10) / 10));
const range = (xs) => {
  const v = xs.filter((x) => typeof x === 'number').sort((a, b) => a - b);
  return v.length > 1 ? ` (${f(v[0])}–${f(v[v.length - 1])})` : '';
};
const col = (rs, get) => rs.map(get);
/// CPU % (100 = one core) that other processes used during a run.
const other = (r) => r.resources.machine.otherPercentMean ??
  Math.max(0, r.resources.machine.busyPercentMean - (r.resources.server?.cpuPercentMean ?? 0) - r.resources.client.cpuPercentMean);
const quietest = (rs) => rs.reduce((a, b) => (other(b) < other(a) ? b : a));
const lines = [];
const table = {};
lines.push(`| run | edits/s | edit → frame p50 | p90 | p99 | p99.9 | max | ack p50 / p99 | paint p50 | frames/s painted (per session) | server CPU % | server RSS MiB | errors | ack / state ordering violations | other processes CPU % |`);
lines.push('|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|');
const quiet = [];
for (const c of CONFIGS.filter((x) => !x.rest)) {
  const rs = runs[c.name];
  if (!rs.length) continue;
  const m = (get) => median(col(rs, get));
  const row = {
    runs: rs.length,
    editsPerSecond: m((r) => r.rates.editsPerSecond),
    p50: m((r) => r.latency.editToFrame.p50), p90: m((r) => r.latency.editToFrame.p90), p99: m((r) => r.latency.editToFrame.p99),
    p99_9: m((r) => r.latency.editToFrame.p99_9), max: m((r) => r.latency.editToFrame.max),
    ackP50: m((r) => r.latency.ack.p50), ackP99: m((r) => r.latency.ack.p99),
    paintP50: m((r) => r.latency.serverPaint.p50),
    framesPerSecond: m((r) => r.rates.distinctFramesPerSecond), framesPerSecondPerSession: m((r) => r.rates.distinctFramesPerSecondPerSession),
    serverCpu: m((r) => r.resources.server?.cpuPercentMean), serverRss: m((r) => r.resources.server?.rssMiBMax),
    errors: rs.reduce((a, r) => a + r.errors.total, 0),
    ackViolations: rs.reduce((a, r) => a + r.ordering.ackRevisionViolations, 0),
    stateViolations: rs.map((r) => r.ordering.stateRevisionViolations),
    machineBusy: m((r) => r.resources.machine.busyPercentMean), steal: m((r) => r.resources.machine.stealPercentMean),
    other: m(other),
  };
  const q = quietest(rs);
  const ql = q.latency.editToFrame;
  quiet.push(`| ${c.label} | ${q.label ?? ''} | ${f(ql.p50)} | ${f(ql.p90)} | ${f(ql.p99)} | ${f(ql.p99_9)} | ${f(ql.max)} | ${f(q.latency.serverPaint.p50)} | ` +
             `${f(q.rates.distinctFramesPerSecond)} (${f(q.rates.distinctFramesPerSecondPerSession)}) | ${f(q.resources.server?.cpuPercentMean)} | ${f(other(q))} |`);
  table[c.name] = {label: c.label, ...row};
  lines.push(`| ${c.label} | ${f(row.editsPerSecond)} | ${f(row.p50)}${range(col(rs, (r) => r.latency.editToFrame.p50))} | ${f(row.p90)} | ` +
             `${f(row.p99)}${range(col(rs, (r) => r.latency.editToFrame.p99))} | ${f(row.p99_9)} | ${f(row.max)}${range(col(rs, (r) => r.latency.editToFrame.max))} | ` +
             `${f(row.ackP50)} / ${f(row.ackP99)} | ${f(row.paintP50)} | ${f(row.framesPerSecond)} (${f(row.framesPerSecondPerSession)}) | ${f(row.serverCpu)} | ` +
             `${f(row.serverRss)} | ${row.errors} | ${row.ackViolations} / ${row.stateViolations.join(', ')} | ${col(rs, (r) => f(other(r))).join(', ')} |`);
}
if (quiet.length) {
  lines.push('');
  lines.push('Quietest run of each (the least CPU used by other processes):');
  lines.push('');
  lines.push('| run | which | edit → frame p50 | p90 | p99 | p99.9 | max | paint p50 | frames/s painted (per session) | server CPU % | other processes CPU % |');
  lines.push('|---|---|---|---|---|---|---|---|---|---|---|');
  lines.push(...quiet);
}
const rest = CONFIGS.find((c) => c.rest);
if (rest && runs.rest.length) {
  const rs = runs.rest;
  const m = (get) => median(col(rs, get));
  const row = {runs: rs.length, ok: rs.map((r) => r.counts.ok), failed: rs.reduce((a, r) => a + r.counts.failed, 0),
               rps: m((r) => r.rates.requestsPerSecond), p50: m((r) => r.latency.texture.p50), p90: m((r) => r.latency.texture.p90),
               p99: m((r) => r.latency.texture.p99), max: m((r) => r.latency.texture.max),
               mugP50: m((r) => r.latency.texture_mug?.p50), cylinderP50: m((r) => r.latency.texture_cylinder?.p50),
               serverCpu: m((r) => r.resources.server?.cpuPercentMean), serverRss: m((r) => r.resources.server?.rssMiBMax),
               other: col(rs, other)};
  table.rest = {label: rest.label, ...row};
  lines.push('');
  lines.push('| REST run | requests/s | p50 | p90 | p99 | max | p50 mug / cylinder | server CPU % | server RSS MiB | failed | other processes CPU % |');
  lines.push('|---|---|---|---|---|---|---|---|---|---|---|');
  lines.push(`| ${rest.label} | ${row.rps} | ${f(row.p50)}${range(col(rs, (r) => r.latency.texture.p50))} | ${f(row.p90)} | ${f(row.p99)} | ${f(row.max)} | ` +
             `${f(row.mugP50)} / ${f(row.cylinderP50)} | ${f(row.serverCpu)} | ${f(row.serverRss)} | ${row.failed} | ${row.other.map(f).join(', ')} |`);
}
const any = Object.values(runs).flat()[0];
const nRuns = Math.max(...Object.values(runs).map((x) => x.length), 0);
const note = any ? `${nRuns} run(s) per configuration, ${any.config.duration} s drags, medians (range over runs in parentheses); ` +
                   `${any.machine.cpus} × ${any.machine.cpuModel}, ${any.machine.memGiB} GiB, kernel ${any.machine.kernel}, node ${any.machine.node}; ` +
                   `server ${any.server.binary ?? any.server.base} (--renderer ${any.server.renderer ?? '?'}); first run ${any.startedAt}` : 'no runs';
mkdirSync(out, {recursive: true});
writeFileSync(join(out, 'table.md'), `${note}\n\n${lines.join('\n')}\n`);
writeFileSync(join(out, 'table.json'), `${JSON.stringify({note, repeats, duration, table}, null, 1)}\n`);
console.log(`${note}\n\n${lines.join('\n')}\n\nwrote ${join(out, 'table.md')}`);
