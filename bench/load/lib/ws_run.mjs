// WebSocket mode: N sessions × C clients per session, each client dragging one constraint of the
// session's sticker with move_constraint edits at R edits/s, open loop, for a bounded time.

import {performance} from 'node:perf_hooks';
import WebSocket from 'ws';

import {SUBPROTOCOL, OPCODE_ATLAS, OPCODE_MESH, parseFrame, parseServerMessage, edits} from '../../../web_client/src/protocol.js';
import {PerSecond, newHistogram, recordMs, summarize} from './stats.mjs';
import {EditTracker, OrderingChecker} from './tracker.mjs';
import {createSession, deleteSession} from './scene.mjs';
import {Sampler, scrapeMetrics, metricsDelta} from './server.mjs';

const now = () => performance.now();
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/// Runs `f` over `items` with at most `k` at a time; results in order.
export async function pool(items, k, f) {
  const out = new Array(items.length);
  let next = 0;
  await Promise.all(Array.from({length: Math.min(k, items.length)}, async () => {
    while (next < items.length) {
      const i = next++;
      out[i] = await f(items[i], i);
    }
  }));
  return out;
}

class Client {
  constructor(run, session, sIndex, cIndex, gIndex) {
    this.run = run;
    this.session = session;
    this.sIndex = sIndex;
    this.cIndex = cIndex;
    this.gIndex = gIndex;
    const k = session.constraints[cIndex % session.constraints.length];
    this.constraint = k.id;
    this.origin = k.image;
    this.drag = `load-s${sIndex}-c${cIndex}-${process.pid}`;
    this.first = cIndex === 0;  // the session's first client also counts distinct frames and paint times
    this.order = new OrderingChecker();
    this.tracker = new EditTracker((r) => run.resolved(this, r));
    this.counts = {scheduled: 0, sent: 0, unsent: 0, acks: 0, states: 0, frames: 0, previews: 0, fulls: 0, frameBytes: 0,
                   meshFrames: 0, errorReplies: 0, unsolicitedErrors: 0, protocolErrors: 0, socketErrors: 0, frameMessageMismatch: 0};
    this.stateRevisions = new Set();
    this.maxBuffered = 0;
    this.closedByUs = false;
    this.earlyClose = null;
    this.pendingFrame = null;  // the binary atlas frame waiting for its `frame` message
    this.k = 0;
  }

  connect(base, timeoutMs) {
    const url = `${base.replace(/^http/, 'ws')}/v1/sessions/${this.session.id}/ws`;
    return new Promise((resolve, reject) => {
      const ws = new WebSocket(url, SUBPROTOCOL, {perMessageDeflate: false, maxPayload: 256 * 1024 * 1024, handshakeTimeout: timeoutMs});
      this.ws = ws;
      let joined = false;
      let hello = false;
      const timer = setTimeout(() => reject(new Error(`client ${this.gIndex}: no hello and first atlas frame in ${timeoutMs / 1000} s`)), timeoutMs);
      this.onJoinStep = (what) => {
        if (what === 'hello') hello = true;
        if (what === 'atlas' && hello && !joined) {
          joined = true;
          clearTimeout(timer);
          resolve();
        }
      };
      ws.on('unexpected-response', (req, res) => {
        clearTimeout(timer);
        reject(new Error(`client ${this.gIndex}: upgrade refused with HTTP ${res.statusCode}`));
        req.destroy();
      });
      ws.on('error', (e) => {
        this.counts.socketErrors++;
        this.run.errorLog(this, 'socket', e.message);
        if (!joined) {
          clearTimeout(timer);
          reject(new Error(`client ${this.gIndex}: ${e.message}`));
        }
      });
      ws.on('close', (code, reason) => {
        if (!this.closedByUs) {
          this.earlyClose = {code, reason: reason.toString(), t: Math.round(now() - (this.run.t0 ?? now()))};
          this.run.errorLog(this, 'early_close', `${code} ${reason}`);
        }
        if (!joined) {
          clearTimeout(timer);
          reject(new Error(`client ${this.gIndex}: closed (${code} ${reason}) before joining`));
        }
        this.closeResolve?.();
      });
      ws.on('message', (data, isBinary) => this.receive(data, isBinary));
    });
  }

  receive(data, isBinary) {
    const t = now();
    if (isBinary) {
      let f;
      try {
        f = parseFrame(data);
      } catch (e) {
        this.counts.protocolErrors++;
        this.run.errorLog(this, 'protocol', e.message);
        return;
      }
      if (f.opcode === OPCODE_MESH) {
        this.counts.meshFrames++;
        return;
      }
      if (f.opcode !== OPCODE_ATLAS) return;
      this.pendingFrame = {revision: f.revision, preview: f.preview, t};
      this.counts.frames++;
      f.preview ? this.counts.previews++ : this.counts.fulls++;
      this.counts.frameBytes += data.byteLength;
      this.order.frame(f.revision, f.preview);
      this.tracker.frame(f.revision, t);
      this.run.frameArrived(this, f, t);
      this.onJoinStep?.('atlas');
      return;
    }
    let m;
    try {
      m = parseServerMessage(data.toString());
    } catch (e) {
      this.counts.protocolErrors++;
      this.run.errorLog(this, 'protocol', e.message);
      return;
    }
    switch (m.op) {
      case 'hello':
        this.helloRevision = m.revision;
        this.onJoinStep?.('hello');
        break;
      case 'ack': {
        this.counts.acks++;
        this.order.ack(m.revision, m.seq);
        const r = this.tracker.ack(m.seq, m.revision, t);
        if (r) this.run.acked(this, r, t);
        break;
      }
      case 'state':
        this.counts.states++;
        this.order.state(m.revision, m.by);
        this.stateRevisions.add(m.revision);
        break;
      case 'frame':
        if (!this.pendingFrame || this.pendingFrame.revision !== m.revision) this.counts.frameMessageMismatch++;
        else if (this.first && this.run.t0 !== undefined && typeof m.seconds === 'number') this.run.painted(this, m);
        this.pendingFrame = null;
        break;
      case 'error':
        if (typeof m.seq === 'number') {
          this.counts.errorReplies++;
          this.tracker.failed(m.seq);
          this.order.reply(m.seq);
        } else {
          this.counts.unsolicitedErrors++;
        }
        this.run.serverError(this, m);
        break;
      default:
        if (typeof m.seq === 'number') this.order.reply(m.seq);
    }
  }

  /// The image point of edit k: a circle of `radius` px through the constraint's own position.
  point(k) {
    const {radius, periodSeconds, rate} = this.run.cfg;
    const a = (2 * Math.PI * k) / (rate * periodSeconds) + (2 * Math.PI * this.gIndex) / 7;
    const a0 = (2 * Math.PI * this.gIndex) / 7;
    const r3 = (x) => Math.round(x * 1000) / 1000;
    return [r3(this.origin[0] + radius * (Math.cos(a) - Math.cos(a0))), r3(this.origin[1] + radius * (Math.sin(a) - Math.sin(a0)))];
  }

  /// Open loop: edit k is due at start + k / rate whatever happened to the earlier ones.
  startSchedule(start, count, interval) {
    this.schedStart = start;
    this.schedCount = count;
    this.interval = interval;
    const tick = () => {
      const t = now();
      while (this.k < this.schedCount && this.due(this.k) <= t) this.send(this.k++, t);
      if (this.k < this.schedCount) this.timer = setTimeout(tick, Math.max(0, this.due(this.k) - now()));
    };
    this.timer = setTimeout(tick, Math.max(0, start - now()));
  }
  due(k) {
    return this.schedStart + k * this.interval;
  }
  send(k, t) {
    const due = this.due(k);
    const seq = k + 1;
    this.counts.scheduled++;
    this.run.scheduled(this, due, t);
    if (this.ws.readyState !== WebSocket.OPEN) {
      this.counts.unsent++;
      return;
    }
    const msg = edits.moveConstraint(this.session.sticker, this.constraint, {image: this.point(k), drag: this.drag});
    msg.seq = seq;
    this.tracker.schedule(seq, due);
    this.ws.send(JSON.stringify(msg));
    this.tracker.sent(seq, t);
    this.counts.sent++;
    if (this.ws.bufferedAmount > this.maxBuffered) this.maxBuffered = this.ws.bufferedAmount;
  }
  stopSchedule() {
    clearTimeout(this.timer);
  }
  close() {
    this.closedByUs = true;
    if (!this.ws || this.ws.readyState === WebSocket.CLOSED) return Promise.resolve();
    const closed = new Promise((r) => (this.closeResolve = r));
    try {
      this.ws.close(1000, 'load client done');
    } catch {
      this.ws.terminate();
    }
    return Promise.race([closed, sleep(3000).then(() => this.ws.terminate())]);
  }
}

class WsRun {
  constructor(cfg, log) {
    this.cfg = cfg;
    this.log = log;
    this.h = {frame: newHistogram(), ack: newHistogram(), sendLag: newHistogram(), frameFromSend: newHistogram(),
              ackFromSend: newHistogram(), paint: newHistogram()};
    this.sec = {frameLat: new PerSecond(), ackLat: new PerSecond(), sent: new PerSecond(), acks: new PerSecond(),
                frames: new PerSecond(), distinctFrames: new PerSecond(), errors: new PerSecond()};
    this.points = [];
    this.errors = [];
    this.serverErrors = {};
  }
  rel(t) {
    return t - this.t0;
  }
  scheduled(c, due, t) {
    recordMs(this.h.sendLag, t - due);
    this.sec.sent.count(this.rel(due));
  }
  acked(c, r, t) {
    recordMs(this.h.ack, r.ackMs);
    recordMs(this.h.ackFromSend, r.ackFromSendMs);
    this.sec.acks.count(this.rel(t));
  }
  resolved(c, r) {
    recordMs(this.h.frame, r.frameMs);
    recordMs(this.h.frameFromSend, r.frameFromSendMs);
    const ts = this.rel(r.tScheduled);
    this.sec.frameLat.add(ts, r.frameMs);
    this.sec.ackLat.add(ts, r.tAck - r.tScheduled);
    this.points.push([ts / 1000, r.frameMs]);
  }
  frameArrived(c, f, t) {
    if (this.t0 === undefined) return;
    this.sec.frames.count(this.rel(t));
    if (c.first) this.sec.distinctFrames.count(this.rel(t));
  }
  painted(c, m) {
    recordMs(this.h.paint, m.seconds * 1000);
  }
  serverError(c, m) {
    const k = String(m.status);
    this.serverErrors[k] = (this.serverErrors[k] ?? 0) + 1;
    this.errorLog(c, 'server', `${m.status} ${m.message}`);
  }
  errorLog(c, kind, message) {
    if (this.t0 !== undefined) this.sec.errors.count(this.rel(now()));
    if (this.errors.length < 50) this.errors.push({client: c?.gIndex, session: c?.sIndex, kind, message, t: this.t0 === undefined ? null : Math.round(this.rel(now()))});
  }
}

export async function runWs(cfg, {base, pid, scenario, log}) {
  const run = new WsRun(cfg, log);
  const result = {mode: 'ws', setup: {}};

  // Sessions, as an asset pipeline would make them.
  const tSetup = now();
  const sessions = await pool(Array.from({length: cfg.sessions}, (_, i) => i), cfg.setupConcurrency, async (i) => {
    const s = await createSession(base, scenario, {mode: cfg.stickerMode});
    log(`session ${i + 1}/${cfg.sessions}: ${s.id} (${s.constraints.length} constraints, ${Math.round(s.timings.total)} ms)`);
    return s;
  });
  result.setup.sessionsSeconds = round3((now() - tSetup) / 1000);
  result.setup.sessionTimingsMs = summarizeTimings(sessions.map((s) => s.timings));
  result.setup.sessionIds = sessions.map((s) => s.id);
  if (cfg.clients > sessions[0].constraints.length)
    log(`note: ${cfg.clients} clients per session but ${sessions[0].constraints.length} constraints: some clients drag the same constraint`);

  // Clients join: hello, mesh frame, first atlas frame.
  const clients = [];
  sessions.forEach((s, si) => {
    for (let ci = 0; ci < cfg.clients; ci++) clients.push(new Client(run, s, si, ci, clients.length));
  });
  const tJoin = now();
  await pool(clients, cfg.setupConcurrency * 4, (c) => c.connect(base, cfg.joinTimeoutSeconds * 1000));
  result.setup.joinSeconds = round3((now() - tJoin) / 1000);
  log(`${clients.length} clients joined in ${result.setup.joinSeconds} s`);
  // Let the joins' paints settle so that the first edits do not queue behind them.
  await sleep(cfg.settleMs);

  const metricsStart = await scrapeMetrics(base);
  const interval = 1000 / cfg.rate;
  const perClient = Math.max(1, Math.floor((cfg.duration * 1000) / interval));
  run.t0 = now() + 100;
  const sampler = new Sampler({pid, intervalMs: cfg.sampleMs, now, t0: run.t0});
  sampler.start();
  // Phases spread the clients over one interval, as independent users would be.
  for (const c of clients) c.startSchedule(run.t0 + (interval * c.gIndex) / clients.length, perClient, interval);
  log(`dragging: ${clients.length} clients × ${cfg.rate} edits/s for ${cfg.duration} s (open loop)`);
  await sleep(run.t0 + cfg.duration * 1000 - now() + interval);
  for (const c of clients) c.stopSchedule();
  const tEnd = now();

  // Drain: the answers to what was sent, within the drain time.
  const live = () => clients.filter((c) => !c.earlyClose);
  while (now() - tEnd < cfg.drainSeconds * 1000 && live().some((c) => c.tracker.unacked || c.tracker.frameless)) await sleep(20);
  const drainSeconds = round3((now() - tEnd) / 1000);
  const samplerOut = sampler.stop();
  const metricsEnd = await scrapeMetrics(base);
  await Promise.all(clients.map((c) => c.close()));
  if (!cfg.keepSessions) await pool(sessions, 4, (s) => deleteSession(base, s.id));

  // Counts.
  const sum = (f) => clients.reduce((a, c) => a + f(c), 0);
  const counts = {};
  for (const k of Object.keys(clients[0].counts)) counts[k] = sum((c) => c.counts[k]);
  counts.unacked = sum((c) => c.tracker.unacked);
  counts.frameless = sum((c) => c.tracker.frameless);
  counts.resolved = run.h.frame.totalCount;
  counts.distinctFrames = sum((c) => (c.first ? c.counts.frames : 0));
  counts.earlyCloses = clients.filter((c) => c.earlyClose).length;
  counts.maxBufferedBytes = Math.max(...clients.map((c) => c.maxBuffered));
  const dragSeconds = cfg.duration;
  const rates = {
    editsPerSecond: round1(counts.sent / dragSeconds),
    acksPerSecond: round1(counts.acks / dragSeconds),
    framesPerSecond: round1(counts.frames / dragSeconds),
    distinctFramesPerSecond: round1(counts.distinctFrames / dragSeconds),
    distinctFramesPerSecondPerSession: round1(counts.distinctFrames / dragSeconds / sessions.length),
    editsPerDistinctFrame: counts.distinctFrames ? round1(counts.acks / counts.distinctFrames) : null,
  };

  const ordering = {
    ackRevisionViolations: sum((c) => c.order.ackRevisionViolations),
    replySeqViolations: sum((c) => c.order.replySeqViolations),
    stateRevisionViolations: sum((c) => c.order.stateRevisionViolations),
    stateRevisionRepeats: sum((c) => c.order.stateRevisionRepeats),
    stateRevisionBackwards: sum((c) => c.order.stateRevisionBackwards),
    clientsWithStateViolations: clients.filter((c) => c.order.stateRevisionViolations).length,
    staleFrames: sum((c) => c.order.staleFrames),
    examples: clients.flatMap((c) => c.order.examples.map((e) => ({client: c.gIndex, ...e}))).slice(0, 20),
  };
  ordering.total = ordering.ackRevisionViolations + ordering.replySeqViolations + ordering.stateRevisionViolations;
  // Every accepted edit is a `state` to every client of its session: how many each client missed.
  const sessionRevisions = new Map();
  for (const c of clients) {
    const acc = sessionRevisions.get(c.sIndex) ?? new Set();
    for (const r of c.stateRevisions) acc.add(r);
    sessionRevisions.set(c.sIndex, acc);
  }
  ordering.statesMissed = sum((c) => {
    const all = sessionRevisions.get(c.sIndex);
    let missed = 0;
    for (const r of all) if (!c.stateRevisions.has(r)) missed++;
    return missed;
  });

  const errors = {
    serverErrorsByStatus: run.serverErrors,
    errorReplies: counts.errorReplies,
    unsolicitedErrors: counts.unsolicitedErrors,
    protocolErrors: counts.protocolErrors + counts.frameMessageMismatch,
    socketErrors: counts.socketErrors,
    earlyCloses: counts.earlyCloses,
    earlyCloseCodes: clients.filter((c) => c.earlyClose).map((c) => ({client: c.gIndex, ...c.earlyClose})).slice(0, 20),
    unsent: counts.unsent,
    unacked: counts.unacked,
    frameless: counts.frameless,
    log: run.errors,
  };
  errors.total = counts.errorReplies + counts.unsolicitedErrors + errors.protocolErrors + counts.socketErrors + counts.earlyCloses +
                 counts.unsent + counts.unacked + counts.frameless;

  // Per second (by the edits' scheduled second; frames and acks by arrival).
  const seconds = [];
  const fl = new Map(run.sec.frameLat.rows().map((r) => [r.t, r]));
  const al = new Map(run.sec.ackLat.rows().map((r) => [r.t, r]));
  const cnt = (ps) => ps.counts();
  const sent = cnt(run.sec.sent), acks = cnt(run.sec.acks), frames = cnt(run.sec.frames), distinct = cnt(run.sec.distinctFrames), errs = cnt(run.sec.errors);
  const last = Math.ceil(cfg.duration + drainSeconds);
  for (let s = 0; s < last; s++) {
    const f = fl.get(s), a = al.get(s);
    seconds.push({t: s, sent: sent.get(s) ?? 0, acks: acks.get(s) ?? 0, frames: frames.get(s) ?? 0, distinctFrames: distinct.get(s) ?? 0,
                  errors: errs.get(s) ?? 0, frameP50: f?.p50 ?? null, frameP99: f?.p99 ?? null, frameMax: f?.max ?? null,
                  ackP50: a?.p50 ?? null, ackP99: a?.p99 ?? null});
  }

  Object.assign(result, {
    drag: {seconds: cfg.duration, drainSeconds, editsPerClient: perClient, intervalMs: round3(interval)},
    counts,
    rates,
    latency: {
      editToFrame: summarize(run.h.frame),
      ack: summarize(run.h.ack),
      sendLag: summarize(run.h.sendLag),
      editToFrameFromSend: summarize(run.h.frameFromSend),
      ackFromSend: summarize(run.h.ackFromSend),
      serverPaint: summarize(run.h.paint),
    },
    ordering,
    errors,
    resources: samplerOut,
    metrics: {start: metricsStart, end: metricsEnd, ...(metricsStart.error || metricsEnd.error ? {} : metricsDelta(metricsStart, metricsEnd))},
    perSecond: seconds,
    points: run.points,
  });
  return result;
}

function summarizeTimings(list) {
  const out = {};
  for (const k of Object.keys(list[0] ?? {})) {
    const xs = list.map((t) => t[k]).filter((x) => x !== undefined).sort((a, b) => a - b);
    out[k] = {median: xs[Math.floor((xs.length - 1) / 2)], max: xs[xs.length - 1]};
  }
  return out;
}

const round1 = (x) => Math.round(x * 10) / 10;
const round3 = (x) => Math.round(x * 1000) / 1000;
