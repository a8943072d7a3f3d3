// The server under load: the loopback-only target check, spawning `flexistickers serve` (so that
// the client knows its PID), /proc sampling of its CPU and RSS (and of this client and the
// machine, which share the cores), and /metrics scrapes.

import {spawn, execFileSync} from 'node:child_process';
import {readFileSync, mkdtempSync, rmSync} from 'node:fs';
import {cpus, tmpdir} from 'node:os';
import {join} from 'node:path';

const NCPU = cpus().length || 1;

/// Only these hosts may be targeted (the server and the load client share one machine).
export const LOOPBACK_HOSTS = new Set(['127.0.0.1', '[::1]']);

/// Parses and checks a base URL: http://127.0.0.1:PORT or http://[::1]:PORT, nothing else.
export function checkTarget(url) {
  let u;
  try {
    u = new URL(url);
  } catch {
    throw new Error(`--url ${JSON.stringify(url)} is not a URL`);
  }
  if (u.protocol !== 'http:') throw new Error(`--url must be http:// (got ${u.protocol})`);
  if (!LOOPBACK_HOSTS.has(u.hostname))
    throw new Error(`refusing to load ${u.hostname}: this load client only targets 127.0.0.1 or [::1]`);
  if (u.username || u.password) throw new Error('--url must not carry credentials');
  return `${u.protocol}//${u.host}`;
}

let clkTck = null;
function clockTicks() {
  if (clkTck === null) {
    try {
      clkTck = Number(execFileSync('getconf', ['CLK_TCK'], {encoding: 'utf8'}).trim()) || 100;
    } catch {
      clkTck = 100;
    }
  }
  return clkTck;
}

/// utime+stime (seconds), threads, RSS and peak RSS (KiB) of a process, or null when it is gone.
export function readProc(pid) {
  try {
    const stat = readFileSync(`/proc/${pid}/stat`, 'utf8');
    const rest = stat.slice(stat.lastIndexOf(')') + 2).split(' ');
    // rest[0] is field 3 (state): utime is field 14, stime 15, num_threads 20.
    const cpuSeconds = (Number(rest[11]) + Number(rest[12])) / clockTicks();
    const status = readFileSync(`/proc/${pid}/status`, 'utf8');
    const kib = (name) => Number(status.match(new RegExp(`^${name}:\\s+(\\d+)`, 'm'))?.[1] ?? NaN);
    return {cpuSeconds, threads: Number(rest[17]), rssKiB: kib('VmRSS'), hwmKiB: kib('VmHWM')};
  } catch {
    return null;
  }
}

/// The machine's CPU counters (/proc/stat "cpu" line), in ticks.
export function readMachineCpu() {
  try {
    const line = readFileSync('/proc/stat', 'utf8').split('\n')[0].trim().split(/\s+/).slice(1).map(Number);
    const [user, nice, system, idle, iowait, irq, softirq, steal = 0] = line;
    return {busy: user + nice + system + irq + softirq, idle: idle + iowait, steal, total: line.slice(0, 8).reduce((a, b) => a + (b || 0), 0)};
  } catch {
    return null;
  }
}

/// Samples every `intervalMs`: the server's CPU % (100 = one core busy) and RSS, this client's
/// CPU % and RSS, and the machine's busy and steal time (all processes; same units). `t` is ms
/// since `t0`.
export class Sampler {
  constructor({pid, intervalMs = 500, now, t0}) {
    this.pid = pid;
    this.intervalMs = intervalMs;
    this.now = now;
    this.t0 = t0;
    this.samples = [];
    this.timer = null;
  }
  start() {
    this.prev = this.snapshot();
    this.first = this.prev;
    this.timer = setInterval(() => this.tick(), this.intervalMs);
  }
  snapshot() {
    return {t: this.now(), server: this.pid ? readProc(this.pid) : null, client: process.cpuUsage(), clientRss: process.memoryUsage().rss,
            machine: readMachineCpu()};
  }
  tick() {
    const cur = this.snapshot();
    const p = this.prev;
    const dt = (cur.t - p.t) / 1000;
    if (dt <= 0) return;
    const s = {t: Math.round(cur.t - this.t0)};
    if (cur.server && p.server) {
      s.serverCpu = round1((100 * (cur.server.cpuSeconds - p.server.cpuSeconds)) / dt);
      s.serverRssMiB = round1(cur.server.rssKiB / 1024);
      s.serverThreads = cur.server.threads;
    } else if (this.pid) {
      s.serverGone = true;
    }
    s.clientCpu = round1((100 * ((cur.client.user - p.client.user) + (cur.client.system - p.client.system))) / 1e6 / dt);
    s.clientRssMiB = round1(cur.clientRss / 1048576);
    if (cur.machine && p.machine) {
      const total = cur.machine.total - p.machine.total;
      // In the units of the process figures: 100 = one core (so 200 = both cores of a 2-core VM).
      if (total > 0) {
        s.machineBusy = round1((100 * NCPU * (cur.machine.busy - p.machine.busy)) / total);
        s.machineSteal = round1((100 * NCPU * (cur.machine.steal - p.machine.steal)) / total);
        // What neither the server nor this client used: other processes on the shared machine.
        s.otherCpu = round1(Math.max(0, s.machineBusy - (s.serverCpu ?? 0) - s.clientCpu));
      }
    }
    this.samples.push(s);
    this.prev = cur;
  }
  stop() {
    clearInterval(this.timer);
    this.timer = null;
    this.tick();
    const last = this.prev;
    const out = {intervalMs: this.intervalMs, samples: this.samples};
    const vals = (k) => this.samples.map((s) => s[k]).filter((x) => Number.isFinite(x));
    const mean = (xs) => (xs.length ? round1(xs.reduce((a, b) => a + b, 0) / xs.length) : null);
    const max = (xs) => (xs.length ? Math.max(...xs) : null);
    const wall = (last.t - this.first.t) / 1000;
    if (this.pid && last.server && this.first.server) {
      out.server = {
        pid: this.pid,
        cpuPercentMean: wall > 0 ? round1((100 * (last.server.cpuSeconds - this.first.server.cpuSeconds)) / wall) : null,
        cpuPercentMax: max(vals('serverCpu')),
        cpuSeconds: round1(last.server.cpuSeconds - this.first.server.cpuSeconds),
        rssMiBStart: round1(this.first.server.rssKiB / 1024),
        rssMiBEnd: round1(last.server.rssKiB / 1024),
        rssMiBMax: max(vals('serverRssMiB')),
        rssPeakMiB: round1(last.server.hwmKiB / 1024),
        threads: last.server.threads,
      };
    }
    out.client = {cpuPercentMean: mean(vals('clientCpu')), cpuPercentMax: max(vals('clientCpu')), rssMiBMax: max(vals('clientRssMiB'))};
    out.machine = {cpus: NCPU, busyPercentMean: mean(vals('machineBusy')), busyPercentMax: max(vals('machineBusy')),
                   otherPercentMean: mean(vals('otherCpu')), otherPercentMax: max(vals('otherCpu')), stealPercentMean: mean(vals('machineSteal')), stealPercentMax: max(vals('machineSteal'))};
    return out;
  }
}

const round1 = (x) => Math.round(x * 10) / 10;

/// Starts `BIN serve` on 127.0.0.1 (or ::1), any free port, a fresh temporary store, no demo.
/// Resolves {base, pid, args, stop(), exited (Promise), stderrTail()}.
export async function spawnServer(bin, {host = '127.0.0.1', renderer = 'cpu', extraArgs = [], startTimeoutMs = 60_000} = {}) {
  if (!['127.0.0.1', '::1'].includes(host)) throw new Error(`--spawn-host must be 127.0.0.1 or ::1 (got ${host})`);
  const data = mkdtempSync(join(tmpdir(), 'flexistickers_load_'));
  const args = ['serve', '--host', host, '--port', '0', '--no-demo', '--data', data, '--renderer', renderer, ...extraArgs];
  const child = spawn(bin, args, {stdio: ['ignore', 'ignore', 'pipe']});
  let err = '';
  const exited = new Promise((resolve) => {
    child.on('exit', (code, signal) => resolve({code, signal}));
    child.on('error', (e) => resolve({code: null, signal: null, error: e.message}));  // could not start
  });
  child.stderr.on('data', (c) => {
    err += c;
    if (err.length > 64_000) err = err.slice(-32_000);
  });
  const started = new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`server did not start in ${startTimeoutMs / 1000} s: ${err}`)), startTimeoutMs);
    const onData = () => {
      const m = err.match(/serving on (http:\/\/\S+)/);
      if (m) {
        clearTimeout(timer);
        child.stderr.off('data', onData);
        resolve(m[1]);
      }
    };
    child.stderr.on('data', onData);
    child.on('error', (e) => {
      clearTimeout(timer);
      reject(new Error(`cannot start ${bin}: ${e.message}`));
    });
    exited.then(({code, signal}) => {
      clearTimeout(timer);
      reject(new Error(`server exited (${code ?? signal}) before serving: ${err}`));
    });
  });
  let base;
  try {
    base = await started;
  } catch (e) {
    // Not serving (hung, crashed, too slow): never leave it behind.
    if (child.exitCode === null && child.signalCode === null) child.kill('SIGKILL');
    await exited;
    rmSync(data, {recursive: true, force: true});
    throw e;
  }
  let stopped = false;
  return {
    base: checkTarget(base),
    pid: child.pid,
    args,
    exited,
    get running() {
      return child.exitCode === null && child.signalCode === null;
    },
    stderrTail: () => err.slice(-4000),
    async stop() {
      if (stopped) return exited;
      stopped = true;
      if (child.exitCode === null && child.signalCode === null) {
        child.kill('SIGTERM');
        const kill = setTimeout(() => child.kill('SIGKILL'), 10_000);
        await exited;
        clearTimeout(kill);
      }
      rmSync(data, {recursive: true, force: true});
      return exited;
    },
  };
}

/// Prometheus text → {name{labels}: value} (comments dropped).
export function parseMetrics(text) {
  const out = {};
  for (const line of text.split('\n')) {
    if (!line || line.startsWith('#')) continue;
    const m = line.match(/^(\S+?(?:\{[^}]*\})?)\s+(\S+)/);
    if (m) out[m[1]] = Number(m[2]);
  }
  return out;
}

export async function scrapeMetrics(base) {
  try {
    const r = await fetch(`${base}/metrics`, {signal: AbortSignal.timeout(5000)});
    if (!r.ok) return {error: `HTTP ${r.status}`};
    return parseMetrics(await r.text());
  } catch (e) {
    return {error: e.message};
  }
}

/// end − start for every series in both (counters and histogram buckets); gauges keep their end
/// value under `end`.
export function metricsDelta(start, end) {
  const delta = {};
  for (const [k, v] of Object.entries(end)) {
    if (typeof v !== 'number' || typeof start[k] !== 'number') continue;
    if (/_total$|_bucket\{|_sum$|_count$/.test(k)) delta[k] = Math.round((v - start[k]) * 1e6) / 1e6;
  }
  const paintCount = delta.flexi_paint_seconds_count, paintSum = delta.flexi_paint_seconds_sum;
  const derived = {};
  if (paintCount > 0) derived.paintSecondsMean = Math.round((paintSum / paintCount) * 1e5) / 1e5;
  return {delta, derived};
}
