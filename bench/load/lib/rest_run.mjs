// REST mode: POST /v1/texture (multipart: mesh, image, constraints, atlas_size, mode) from K
// workers over a mix of meshes, for a bounded count and time. Closed loop by default (each worker
// sends its next request when the previous one is answered: throughput at concurrency K); with
// --rate, open loop (request i is due at t0 + i/rate, latency from that time; at most K in flight,
// later ones wait their turn and their wait counts).

import {performance} from 'node:perf_hooks';

import {PerSecond, newHistogram, recordMs, summarize} from './stats.mjs';
import {Sampler, scrapeMetrics, metricsDelta} from './server.mjs';

const now = () => performance.now();
const round3 = (x) => Math.round(x * 1000) / 1000;

function form(c, cfg) {
  const fd = new FormData();
  fd.append('mesh', new Blob([c.obj], {type: 'application/octet-stream'}), 'model.obj');
  fd.append('image', new Blob([c.photo], {type: 'image/png'}), 'photo.png');
  fd.append('constraints', c.constraintsText);
  if (cfg.atlasSize) fd.append('atlas_size', String(cfg.atlasSize));
  if (cfg.textureMode) fd.append('mode', cfg.textureMode);
  return fd;
}

async function textureOnce(base, c, cfg) {
  const r = await fetch(`${base}/v1/texture`, {method: 'POST', body: form(c, cfg), signal: AbortSignal.timeout(cfg.requestTimeoutSeconds * 1000)});
  const body = new Uint8Array(await r.arrayBuffer());
  const out = {status: r.status, bytes: body.byteLength, painted: Number(r.headers.get('x-painted-texels'))};
  if (r.status !== 200) out.error = `HTTP ${r.status} ${Buffer.from(body.subarray(0, 300)).toString()}`;
  else if (r.headers.get('content-type') !== 'model/gltf-binary' || Buffer.from(body.subarray(0, 4)).toString() !== 'glTF')
    out.error = `not a GLB (${r.headers.get('content-type')})`;
  else if (!(out.painted > 0)) out.error = 'X-Painted-Texels is not positive';
  return out;
}

export async function runRest(cfg, {base, pid, scenarios, log}) {
  const all = newHistogram();
  const byMesh = Object.fromEntries(scenarios.map((c) => [c.name, {hist: newHistogram(), ok: 0, errors: 0, faces: c.faces}]));
  const sec = {lat: new PerSecond(), done: new PerSecond()};
  const points = [];
  const statuses = {};
  const errors = [];
  let issued = 0, ok = 0, failed = 0, bytes = 0;

  const metricsStart = await scrapeMetrics(base);
  const t0 = now() + 50;
  const deadline = t0 + cfg.duration * 1000;
  const sampler = new Sampler({pid, intervalMs: cfg.sampleMs, now, t0});
  sampler.start();
  const openLoop = cfg.rate > 0;
  log(`REST: POST /v1/texture × ${cfg.requests} (at most ${cfg.duration} s), concurrency ${cfg.concurrency}, meshes ${scenarios.map((c) => c.name).join(', ')}` +
      (openLoop ? `, open loop at ${cfg.rate} req/s` : ', closed loop'));
  const worker = async () => {
    for (;;) {
      if (issued >= cfg.requests) return;
      const i = issued++;
      const due = openLoop ? t0 + (i * 1000) / cfg.rate : null;
      if (openLoop) {
        if (due >= deadline) return;
        const wait = due - now();
        if (wait > 0) await new Promise((r) => setTimeout(r, wait));
      } else if (now() >= deadline) {
        return;
      }
      const c = scenarios[i % scenarios.length];
      const start = openLoop ? due : now();
      let r;
      try {
        r = await textureOnce(base, c, cfg);
      } catch (e) {
        r = {status: 0, error: e.message, bytes: 0};
      }
      const t = now();
      const ms = t - start;
      statuses[r.status] = (statuses[r.status] ?? 0) + 1;
      if (r.error) {
        failed++;
        byMesh[c.name].errors++;
        if (errors.length < 20) errors.push({request: i, mesh: c.name, message: r.error});
        continue;
      }
      ok++;
      bytes += r.bytes;
      recordMs(all, ms);
      recordMs(byMesh[c.name].hist, ms);
      sec.lat.add(start - t0, ms);
      sec.done.count(t - t0);
      points.push([(start - t0) / 1000, ms]);
    }
  };
  await Promise.all(Array.from({length: cfg.concurrency}, worker));
  const wall = (now() - t0) / 1000;
  const resources = sampler.stop();
  const metricsEnd = await scrapeMetrics(base);
  const lat = new Map(sec.lat.rows().map((r) => [r.t, r]));
  const done = sec.done.counts();
  const perSecond = [];
  for (let s = 0; s < Math.ceil(wall); s++)
    perSecond.push({t: s, completed: done.get(s) ?? 0, p50: lat.get(s)?.p50 ?? null, p99: lat.get(s)?.p99 ?? null, max: lat.get(s)?.max ?? null});
  return {
    mode: 'rest',
    counts: {requests: ok + failed, ok, failed, notIssued: Math.max(0, cfg.requests - ok - failed), responseBytes: bytes, statuses},
    rates: {wallSeconds: round3(wall), requestsPerSecond: round3(ok / wall)},
    latency: {texture: summarize(all), ...Object.fromEntries(Object.entries(byMesh).map(([k, v]) => [`texture_${k}`, summarize(v.hist)]))},
    meshes: Object.fromEntries(Object.entries(byMesh).map(([k, v]) => [k, {faces: v.faces, ok: v.hist.totalCount, errors: v.errors}])),
    errors: {total: failed, log: errors},
    resources,
    metrics: {start: metricsStart, end: metricsEnd, ...(metricsStart.error || metricsEnd.error ? {} : metricsDelta(metricsStart, metricsEnd))},
    perSecond,
    points,
  };
}
