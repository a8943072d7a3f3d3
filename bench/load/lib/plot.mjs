// A hand-written SVG chart: panels stacked over one time axis (seconds since the run started),
// each with dots and lines on a linear or log y axis, optionally a second y axis on the right.

const esc = (s) => String(s).replace(/&/g, '&amp;').replace(/</g, '&lt;').replace(/>/g, '&gt;');
const fmt = (v) => (Math.abs(v) >= 100 || Number.isInteger(v) ? String(Math.round(v)) : String(Math.round(v * 10) / 10));

function niceCeil(v) {
  if (!(v > 0)) return 1;
  const p = 10 ** Math.floor(Math.log10(v));
  for (const m of [1, 2, 2.5, 5, 10]) if (m * p >= v) return m * p;
  return 10 * p;
}

function linearTicks(max) {
  const step = niceCeil(max / 5);
  const ticks = [];
  for (let v = 0; v <= max + 1e-9; v += step) ticks.push(v);
  return ticks;
}

function logTicks(lo, hi) {
  const ticks = [];
  for (let e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e++)
    for (const m of [1, 2, 5]) {
      const v = m * 10 ** e;
      if (v >= lo * 0.999 && v <= hi * 1.001) ticks.push(v);
    }
  return ticks;
}

function axisOf(series, log) {
  const ys = series.flatMap((s) => s.data.map((p) => p[1])).filter((y) => Number.isFinite(y) && (!log || y > 0));
  if (log) {
    const lo = ys.length ? 10 ** Math.floor(Math.log10(Math.min(...ys))) : 1;
    const hi = ys.length ? 10 ** Math.ceil(Math.log10(Math.max(...ys) * 1.0001)) : 10;
    return {log, lo, hi: Math.max(hi, lo * 10), ticks: logTicks(lo, Math.max(hi, lo * 10))};
  }
  const hi = niceCeil((ys.length ? Math.max(...ys) : 1) * 1.05);
  return {log, lo: 0, hi, ticks: linearTicks(hi)};
}

/// svgChart({title, subtitle: [lines], xMax, xLabel, panels: [{title, height, log, yLabel, y2Label,
/// series: [{kind: 'dots'|'line', data: [[x, y]...], color, label, axis: 1|2, dash, opacity}]}]})
export function svgChart({title, subtitle = [], xMax, xLabel = 'seconds since the start of the run', panels, width = 1000}) {
  const left = 72, right = 80, top = 40 + 16 * subtitle.length, gap = 46;
  const plotW = width - left - right;
  const xs = (x) => left + (plotW * Math.max(0, Math.min(x, xMax))) / xMax;
  let y = top;
  const out = [];
  for (const p of panels) {
    const h = p.height ?? 220;
    const y0 = y + 34;  // the panel's title, then its legend, then the plot
    const a1 = axisOf(p.series.filter((s) => (s.axis ?? 1) === 1), p.log);
    const a2series = p.series.filter((s) => s.axis === 2);
    const a2 = a2series.length ? axisOf(a2series, false) : null;
    const scale = (a) => (v) => {
      const f = a.log ? (Math.log10(Math.max(v, a.lo)) - Math.log10(a.lo)) / (Math.log10(a.hi) - Math.log10(a.lo)) : (v - a.lo) / (a.hi - a.lo);
      return y0 + h - h * Math.max(0, Math.min(1, f));
    };
    const ys1 = scale(a1), ys2 = a2 ? scale(a2) : null;
    out.push(`<text x="${left}" y="${y0 - 22}" class="pt">${esc(p.title)}</text>`);
    out.push(`<rect x="${left}" y="${y0}" width="${plotW}" height="${h}" class="frame"/>`);
    for (const t of a1.ticks) {
      const ty = ys1(t);
      out.push(`<line x1="${left}" x2="${left + plotW}" y1="${ty}" y2="${ty}" class="grid"/><text x="${left - 6}" y="${ty + 4}" class="yt">${fmt(t)}</text>`);
    }
    if (a2) for (const t of a2.ticks) out.push(`<text x="${left + plotW + 6}" y="${ys2(t) + 4}" class="yt2">${fmt(t)}</text>`);
    out.push(`<text transform="translate(${left - 52},${y0 + h / 2}) rotate(-90)" class="yl">${esc(p.yLabel ?? '')}</text>`);
    if (a2) out.push(`<text transform="translate(${left + plotW + 46},${y0 + h / 2}) rotate(90)" class="yl">${esc(p.y2Label ?? '')}</text>`);
    for (const t of linearTicks(xMax)) out.push(`<line x1="${xs(t)}" x2="${xs(t)}" y1="${y0 + h}" y2="${y0 + h + 4}" class="ax"/><text x="${xs(t)}" y="${y0 + h + 16}" class="xt">${fmt(t)}</text>`);
    for (const s of p.series) {
      const sy = s.axis === 2 ? ys2 : ys1;
      const pts = s.data.filter((q) => Number.isFinite(q[1]) && (!(s.axis === 2 ? false : a1.log) || q[1] > 0));
      if (s.kind === 'dots') {
        const r = s.radius ?? 1.3;
        const dots = pts.map((q) => `M${xs(q[0]).toFixed(1)} ${sy(q[1]).toFixed(1)}h0`).join('');
        out.push(`<path d="${dots}" stroke="${s.color}" stroke-width="${2 * r}" stroke-linecap="round" opacity="${s.opacity ?? 0.35}" fill="none"/>`);
      } else if (pts.length) {
        // Break the line where a point is missing (null), so that gaps stay visible.
        let d = '';
        let pen = false;
        for (const q of s.data) {
          if (!Number.isFinite(q[1]) || (a1.log && s.axis !== 2 && q[1] <= 0)) {
            pen = false;
            continue;
          }
          d += `${pen ? 'L' : 'M'}${xs(q[0]).toFixed(1)} ${sy(q[1]).toFixed(1)}`;
          pen = true;
        }
        out.push(`<path d="${d}" stroke="${s.color}" stroke-width="${s.width ?? 1.6}" fill="none"${s.dash ? ` stroke-dasharray="${s.dash}"` : ''}/>`);
      }
    }
    // Legend, one row between the title and the plot.
    let lx = left;
    for (const s of p.series) {
      out.push(`<line x1="${lx}" x2="${lx + 16}" y1="${y0 - 9}" y2="${y0 - 9}" stroke="${s.color}" stroke-width="${s.kind === 'dots' ? 4 : 2}"${s.dash ? ` stroke-dasharray="${s.dash}"` : ''}/><text x="${lx + 20}" y="${y0 - 5}" class="lg">${esc(s.label)}${s.axis === 2 ? ' (right axis)' : ''}</text>`);
      lx += 6.2 * (s.label.length + (s.axis === 2 ? 13 : 0)) + 40;
    }
    y = y0 + h + gap;
  }
  out.push(`<text x="${left + plotW / 2}" y="${y - gap + 34}" class="xl">${esc(xLabel)}</text>`);
  const height = y - gap + 46;
  const head = [`<text x="${left}" y="24" class="title">${esc(title)}</text>`,
                ...subtitle.map((s, i) => `<text x="${left}" y="${42 + 16 * i}" class="sub">${esc(s)}</text>`)];
  return `<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="${width}" height="${height}" viewBox="0 0 ${width} ${height}" font-family="DejaVu Sans, Helvetica, Arial, sans-serif">
<style>
.title{font-size:16px;font-weight:bold}.sub{font-size:12px;fill:#444}.pt{font-size:13px;font-weight:bold}
.frame{fill:#fcfcfc;stroke:#999}.grid{stroke:#e3e3e3}.ax{stroke:#999}
.yt{font-size:11px;text-anchor:end;fill:#333}.yt2{font-size:11px;fill:#333}.xt{font-size:11px;text-anchor:middle;fill:#333}
.yl,.xl{font-size:12px;text-anchor:middle;fill:#333}.lg{font-size:11px;fill:#333}
</style>
<rect width="100%" height="100%" fill="white"/>
${head.join('\n')}
${out.join('\n')}
</svg>
`;
}

/// At most `max` points, evenly thinned (the extremes of each stride kept so that spikes show).
export function thin(points, max = 40000) {
  if (points.length <= max) return points;
  const stride = Math.ceil(points.length / (max / 2));
  const out = [];
  for (let i = 0; i < points.length; i += stride) {
    const chunk = points.slice(i, i + stride);
    let lo = chunk[0], hi = chunk[0];
    for (const q of chunk) {
      if (q[1] < lo[1]) lo = q;
      if (q[1] > hi[1]) hi = q;
    }
    out.push(lo);
    if (hi !== lo) out.push(hi);
  }
  return out;
}

const ms = (x) => (x === null || x === undefined ? '?' : x >= 100 ? Math.round(x) : Math.round(x * 10) / 10);
const mid = (rows, key) => rows.map((r) => [r.t + 0.5, r[key]]);

/// The WebSocket run's chart: latency over time, rates, server resources.
export function wsChart(res) {
  const c = res.config, l = res.latency.editToFrame, a = res.latency.ack, s = res.resources.server ?? {};
  const xMax = Math.max(1, Math.ceil(res.drag.seconds + res.drag.drainSeconds));
  const rs = res.resources.samples.map((q) => ({...q, t: q.t / 1000}));
  return svgChart({
    title: `flexistickers load: ${c.sessions} session(s) × ${c.clients} client(s) × ${c.rate} edits/s, ${c.duration} s, open loop` +
           (c.label ? ` — ${c.label}` : ''),
    subtitle: [
      `edit → frame (from the scheduled time): p50 ${ms(l.p50)}, p90 ${ms(l.p90)}, p99 ${ms(l.p99)}, p99.9 ${ms(l.p99_9)}, max ${ms(l.max)} ms (${l.count} edits)`,
      `ack p50 ${ms(a.p50)}, p99 ${ms(a.p99)} ms; server paint p50 ${ms(res.latency.serverPaint.p50)} ms; ` +
      `${res.counts.sent} edits sent, ${res.counts.acks} acks, ${res.counts.distinctFrames} frames painted, ${res.counts.frames} received`,
      `${res.errors.total} errors; ordering violations: ${res.ordering.ackRevisionViolations} ack, ${res.ordering.stateRevisionViolations} state; ` +
      `server CPU ${s.cpuPercentMean ?? '?'} %, RSS ≤ ${s.rssMiBMax ?? '?'} MiB; other processes ${res.resources.machine.otherPercentMean ?? '?'} %`,
      `${res.machine.cpus} × ${res.machine.cpuModel}, ${res.server.renderer ?? ''} renderer; ${res.startedAt}`,
    ],
    xMax,
    panels: [
      {title: 'edit → first atlas frame showing it, ms (log scale)', height: 260, log: true, yLabel: 'latency (ms)',
       series: [
         {kind: 'dots', data: thin(res.points), color: '#888', label: 'one edit'},
         {kind: 'line', data: mid(res.perSecond, 'frameP50'), color: '#1f77b4', label: 'p50 / s'},
         {kind: 'line', data: mid(res.perSecond, 'frameP99'), color: '#d62728', label: 'p99 / s'},
         {kind: 'line', data: mid(res.perSecond, 'ackP99'), color: '#2ca02c', label: 'ack p99 / s', dash: '4 3'},
       ]},
      {title: 'per second', height: 160, yLabel: 'per second',
       series: [
         {kind: 'line', data: mid(res.perSecond, 'sent'), color: '#1f77b4', label: 'edits sent'},
         {kind: 'line', data: mid(res.perSecond, 'acks'), color: '#2ca02c', label: 'acks', dash: '5 3'},
         {kind: 'line', data: mid(res.perSecond, 'frames'), color: '#aaa', label: 'frames received (all clients)'},
         {kind: 'line', data: mid(res.perSecond, 'distinctFrames'), color: '#9467bd', label: 'frames painted'},
       ]},
      resourcePanel(rs),
    ],
  });
}

function resourcePanel(rs) {
  return {title: 'server process, load client and machine (100 % = one core)', height: 150, yLabel: 'CPU %', y2Label: 'server RSS (MiB)',
          series: [
            {kind: 'line', data: rs.map((s) => [s.t, s.serverCpu]), color: '#d62728', label: 'server CPU %'},
            {kind: 'line', data: rs.map((s) => [s.t, s.clientCpu]), color: '#ff7f0e', label: 'load client CPU %', dash: '4 3'},
            {kind: 'line', data: rs.map((s) => [s.t, s.otherCpu ?? null]), color: '#8c564b', label: 'other processes %'},
            {kind: 'line', data: rs.map((s) => [s.t, s.machineSteal]), color: '#555', label: 'steal %', dash: '2 2'},
            {kind: 'line', data: rs.map((s) => [s.t, s.serverRssMiB]), color: '#1f77b4', label: 'server RSS', axis: 2},
          ]};
}

/// The REST run's chart: request latency over time, completions per second, resources.
export function restChart(res) {
  const c = res.config, l = res.latency.texture;
  const xMax = Math.max(1, Math.ceil(res.rates.wallSeconds));
  const rs = res.resources.samples.map((s) => ({...s, t: s.t / 1000}));
  return svgChart({
    title: `flexistickers load: POST /v1/texture, concurrency ${c.concurrency}, ${c.requests} requests, meshes ${c.meshes.join(' + ')}`,
    subtitle: [`latency p50 ${ms(l.p50)}, p90 ${ms(l.p90)}, p99 ${ms(l.p99)}, max ${ms(l.max)} ms; ${res.rates.requestsPerSecond} requests/s; ${res.errors.total} errors` +
               `; server CPU ${res.resources.server?.cpuPercentMean ?? '?'} %, RSS ≤ ${res.resources.server?.rssMiBMax ?? '?'} MiB`,
               `${res.machine.cpus} × ${res.machine.cpuModel}; ${res.startedAt}`],
    xMax,
    panels: [
      {title: 'request latency, ms (log scale; x = start of the request)', height: 240, log: true, yLabel: 'latency (ms)',
       series: [{kind: 'dots', data: res.points, color: '#444', label: 'one request', radius: 2.5, opacity: 0.6}]},
      {title: 'requests completed per second', height: 120, yLabel: 'per second',
       series: [{kind: 'line', data: mid(res.perSecond, 'completed'), color: '#2ca02c', label: 'completed'}]},
      resourcePanel(rs),
    ],
  });
}
