// Unit tests of the load client's pure parts (no npm packages, no server): edit → ack → frame
// matching from the scheduled time, the ordering checks, the loopback-only target check, the
// /metrics parser and the SVG writer.
//
//   node --test bench/load/test/tracker.test.mjs
import {test} from 'node:test';
import assert from 'node:assert/strict';

import {EditTracker, OrderingChecker} from '../lib/tracker.mjs';
import {checkTarget, parseMetrics, metricsDelta} from '../lib/server.mjs';
import {svgChart, thin} from '../lib/plot.mjs';

function tracker() {
  const got = [];
  return {t: new EditTracker((r) => got.push(r)), got};
}

test('latency counts from the scheduled time, not the send time', () => {
  const {t, got} = tracker();
  t.schedule(1, 100);
  t.sent(1, 130);  // the client was 30 ms late: still counted
  assert.deepEqual(t.ack(1, 5, 140), {ackMs: 40, ackFromSendMs: 10});
  assert.equal(t.frameless, 1);
  t.frame(4, 150);  // an older revision does not resolve it
  assert.equal(got.length, 0);
  t.frame(5, 190);
  assert.equal(got.length, 1);
  assert.equal(got[0].frameMs, 90);
  assert.equal(got[0].frameFromSendMs, 60);
  assert.equal(t.frameless, 0);
  assert.equal(t.unacked, 0);
});

test('one frame resolves every edit it shows (coalescing); a newer revision counts', () => {
  const {t, got} = tracker();
  for (let k = 1; k <= 3; k++) {
    t.schedule(k, 10 * k);
    t.sent(k, 10 * k);
  }
  t.ack(1, 11, 15);
  t.ack(2, 12, 25);
  t.ack(3, 13, 35);
  t.frame(12, 60);
  assert.deepEqual(got.map((r) => [r.seq, r.frameMs]), [[1, 50], [2, 40]]);
  t.frame(20, 80);  // newer than 13: shows it too
  assert.deepEqual(got.map((r) => r.seq), [1, 2, 3]);
  assert.equal(got[2].frameMs, 50);
});

test('a frame that overtakes the ack resolves the edit at the frame, not the ack', () => {
  const {t, got} = tracker();
  t.schedule(1, 0);
  t.sent(1, 0);
  t.frame(6, 30);
  t.frame(7, 50);
  t.ack(1, 7, 70);
  assert.equal(got.length, 1);
  assert.equal(got[0].tFrame, 50);
  assert.equal(got[0].frameMs, 50);
});

test('errors and unknown acks', () => {
  const {t, got} = tracker();
  t.schedule(1, 0);
  t.schedule(2, 10);
  assert.equal(t.failed(1), true);
  assert.equal(t.ack(9, 3, 20), null);
  assert.equal(t.unknownAcks, 1);
  assert.equal(t.unacked, 1);
  t.frame(100, 30);
  assert.equal(got.length, 0);
});

test('ordering: acks increase, replies in order, states strictly increase, stale frames counted', () => {
  const o = new OrderingChecker();
  o.ack(3, 1);
  o.ack(5, 2);
  o.ack(5, 3);  // the same revision twice: a violation
  o.ack(4, 4);  // backwards: a violation
  assert.equal(o.ackRevisionViolations, 2);
  o.reply(2);   // a reply to an earlier message after later ones
  assert.equal(o.replySeqViolations, 1);
  o.state(3, 7);
  o.state(5, 8);
  o.state(4, 7);  // older than the newest seen (5): backwards
  o.state(6, 8);
  o.state(7, 7);
  assert.equal(o.stateRevisionBackwards, 1);
  assert.equal(o.stateRevisionRepeats, 0);
  o.state(7, 7);  // the newest again: a repeat
  assert.equal(o.stateRevisionRepeats, 1);
  assert.equal(o.stateRevisionViolations, 2);
  assert.equal(o.frame(5, true), false);
  assert.equal(o.frame(5, false), false);  // a full frame may replace a preview of its revision
  assert.equal(o.frame(5, true), true);    // never the other way round
  assert.equal(o.frame(4, false), true);
  assert.equal(o.frame(6, true), false);
  assert.equal(o.staleFrames, 2);
  assert.ok(o.examples.length > 0);
});

test('targets: only 127.0.0.1 and [::1]', () => {
  assert.equal(checkTarget('http://127.0.0.1:8080/'), 'http://127.0.0.1:8080');
  assert.equal(checkTarget('http://[::1]:9000'), 'http://[::1]:9000');
  for (const bad of ['http://localhost:8080', 'http://10.0.0.1:8080', 'http://example.com', 'https://127.0.0.1:8080',
                     'http://127.0.0.2:8080', 'http://user:pw@127.0.0.1:8080', 'not a url'])
    assert.throws(() => checkTarget(bad), undefined, bad);
});

test('metrics: parse and delta', () => {
  const a = parseMetrics('# HELP x\nflexi_frames_total 3\nflexi_paint_seconds_bucket{le="0.1"} 2\nflexi_paint_seconds_sum 0.2\nflexi_paint_seconds_count 2\nflexi_live_sessions 1\n');
  const b = parseMetrics('flexi_frames_total 10\nflexi_paint_seconds_bucket{le="0.1"} 5\nflexi_paint_seconds_sum 0.8\nflexi_paint_seconds_count 8\nflexi_live_sessions 2\n');
  assert.equal(a['flexi_paint_seconds_bucket{le="0.1"}'], 2);
  const d = metricsDelta(a, b);
  assert.equal(d.delta.flexi_frames_total, 7);
  assert.equal(d.delta['flexi_paint_seconds_bucket{le="0.1"}'], 3);
  assert.equal(d.delta.flexi_live_sessions, undefined);
  assert.equal(d.derived.paintSecondsMean, 0.1);
});

test('svg: a chart with log and linear panels, a second axis and gaps', () => {
  const svg = svgChart({
    title: 'a <test> & more',
    subtitle: ['line'],
    xMax: 10,
    panels: [
      {title: 'latency', log: true, yLabel: 'ms', series: [{kind: 'dots', data: [[1, 5], [2, 500]], color: '#000', label: 'dots'},
                                                          {kind: 'line', data: [[1, 10], [2, null], [3, 20]], color: '#f00', label: 'p50'}]},
      {title: 'rates', yLabel: '/s', y2Label: 'MiB', series: [{kind: 'line', data: [[0, 1], [9, 3]], color: '#00f', label: 'a'},
                                                             {kind: 'line', data: [[0, 100], [9, 300]], color: '#0f0', label: 'b', axis: 2}]},
    ],
  });
  assert.match(svg, /^<\?xml/);
  assert.match(svg, /<\/svg>\s*$/);
  assert.match(svg, /a &lt;test&gt; &amp; more/);
  assert.equal((svg.match(/<path /g) ?? []).length, 4);
  assert.ok(!/NaN|undefined|Infinity/.test(svg));
  const many = Array.from({length: 1000}, (_, i) => [i, i % 7]);
  assert.ok(thin(many, 100).length <= 100);
});
