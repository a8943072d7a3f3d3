// Latency statistics of the load client: HDR histograms (hdr-histogram-js, microseconds, 3
// significant digits) and per-second series.

import * as hdr from 'hdr-histogram-js';

/// Percentiles every summary reports (the task's p50/p90/p99/p99.9 plus max).
export const PERCENTILES = [50, 90, 99, 99.9];

export function newHistogram() {
  // 1 µs .. 1 h, auto-resizing beyond; 3 significant digits (0.1 % error).
  return hdr.build({lowestDiscernibleValue: 1, highestTrackableValue: 3_600_000_000, numberOfSignificantValueDigits: 3,
                    bitBucketSize: 32, autoResize: true, useWebAssembly: false});
}

/// Records a latency in milliseconds (float) into a microsecond histogram.
export function recordMs(h, ms) {
  h.recordValue(Math.max(1, Math.round(ms * 1000)));
}

const round3 = (x) => Math.round(x * 1000) / 1000;

/// {count, min, mean, p50, p90, p99, p99_9, max} in milliseconds (null fields when empty).
export function summarize(h) {
  const n = h.totalCount;
  const out = {count: n};
  const ms = (us) => (n ? round3(us / 1000) : null);
  out.min = ms(h.minNonZeroValue);
  out.mean = ms(h.mean);
  // getValueAtPercentile answers the top of the value's bucket: never above the true maximum.
  for (const p of PERCENTILES) out[`p${String(p).replace('.', '_')}`] = ms(Math.min(h.getValueAtPercentile(p), h.maxValue));
  out.max = ms(h.maxValue);
  return out;
}

/// Exact quantile of a sorted array (nearest rank).
export function quantileSorted(xs, p) {
  if (!xs.length) return null;
  const i = Math.min(xs.length - 1, Math.max(0, Math.ceil((p / 100) * xs.length) - 1));
  return xs[i];
}

/// Values bucketed by whole seconds since the run's start: add(t_ms, value); rows() gives
/// {t, count, p50, p99, max} per second (t = the second's start, in seconds).
export class PerSecond {
  constructor() {
    this.buckets = new Map();
  }
  add(tMs, value) {
    const s = Math.floor(tMs / 1000);
    let b = this.buckets.get(s);
    if (!b) this.buckets.set(s, (b = []));
    b.push(value);
  }
  count(tMs, n = 1) {
    const s = Math.floor(tMs / 1000);
    this.buckets.set(s, (this.buckets.get(s) ?? 0) + n);
  }
  counts() {
    return new Map([...this.buckets].sort((a, b) => a[0] - b[0]));
  }
  rows() {
    return [...this.buckets.keys()].sort((a, b) => a - b).map((s) => {
      const xs = this.buckets.get(s).slice().sort((a, b) => a - b);
      return {t: s, count: xs.length, p50: round3(quantileSorted(xs, 50)), p99: round3(quantileSorted(xs, 99)), max: round3(xs[xs.length - 1])};
    });
  }
}
