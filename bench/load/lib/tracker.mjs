// Per-client bookkeeping of the WebSocket mode, without npm dependencies (unit-tested by
// bench/load/test/tracker.test.mjs): matching each edit to its ack and to the first atlas frame
// that shows it, and the protocol's ordering guarantees.

/// One client's edits from schedule to frame. Times are milliseconds on one monotonic clock.
///
///  schedule(seq, tScheduled)   edit `seq` was due at tScheduled (whether or not it went out then)
///  sent(seq, tSent)            it was written to the socket
///  ack(seq, revision, t)       its ack arrived: returns {ackMs, ackFromSendMs} or null (unknown seq)
///  failed(seq)                 an `error` answered it: it will get no ack
///  frame(revision, t)          an atlas frame of `revision` arrived
///
/// An edit is resolved by the first atlas frame whose revision is >= its ack's revision that
/// arrives at this client, *including a frame that arrived before the ack* (painting runs apart
/// from acks, so a frame may overtake the ack): onResolved({seq, tScheduled, tSent, tAck, tFrame,
/// revision, frameMs, frameFromSendMs}). Latencies are from tScheduled (open loop: a server that
/// stalls the client cannot hide the queueing), the *FromSend ones from tSent (diagnostic only).
export class EditTracker {
  constructor(onResolved, {frameMemory = 512} = {}) {
    this.onResolved = onResolved;
    this.edits = new Map();       // seq -> {tScheduled, tSent}
    this.awaitingFrame = [];      // acked edits waiting for a frame: {seq, revision, ...}
    this.frames = [];             // recent frames in arrival order: [revision, t]
    this.frameMemory = frameMemory;
    this.maxFrameRevision = -1;
    this.unknownAcks = 0;
  }

  schedule(seq, tScheduled) {
    this.edits.set(seq, {tScheduled, tSent: null});
  }

  sent(seq, tSent) {
    const e = this.edits.get(seq);
    if (e) e.tSent = tSent;
  }

  failed(seq) {
    return this.edits.delete(seq);
  }

  ack(seq, revision, t) {
    const e = this.edits.get(seq);
    if (!e) {
      this.unknownAcks++;
      return null;
    }
    this.edits.delete(seq);
    const rec = {seq, revision, tScheduled: e.tScheduled, tSent: e.tSent ?? e.tScheduled, tAck: t};
    const out = {ackMs: t - rec.tScheduled, ackFromSendMs: t - rec.tSent};
    if (this.maxFrameRevision >= revision) {
      // A frame showing this revision (or a newer one) already came: the earliest such one.
      const hit = this.frames.find(([r]) => r >= revision);
      this.resolve(rec, hit ? hit[1] : t);
    } else {
      this.awaitingFrame.push(rec);
    }
    return out;
  }

  frame(revision, t) {
    if (revision > this.maxFrameRevision) this.maxFrameRevision = revision;
    this.frames.push([revision, t]);
    if (this.frames.length > this.frameMemory) this.frames.splice(0, this.frames.length - this.frameMemory);
    if (!this.awaitingFrame.length) return;
    const still = [];
    for (const rec of this.awaitingFrame) {
      if (rec.revision <= revision) this.resolve(rec, t);
      else still.push(rec);
    }
    this.awaitingFrame = still;
  }

  resolve(rec, tFrame) {
    this.onResolved({...rec, tFrame, frameMs: tFrame - rec.tScheduled, frameFromSendMs: tFrame - rec.tSent});
  }

  /// Edits still without an ack, and acked edits still without a frame.
  get unacked() {
    return this.edits.size;
  }
  get frameless() {
    return this.awaitingFrame.length;
  }
}

/// Per-client ordering checks (protocol/README.md "Ordering and frames"): ack revisions increase,
/// replies come in the order of the client's messages (seq), `state` revisions strictly increase;
/// atlas frames older than the newest one shown are counted (clients must drop them; not a
/// protocol violation).
export class OrderingChecker {
  constructor() {
    this.lastAckRevision = -1;
    this.lastReplySeq = -Infinity;
    this.lastStateRevision = -1;
    this.maxFrameRevision = -1;
    this.maxFrameFull = false;
    this.ackRevisionViolations = 0;
    this.replySeqViolations = 0;
    // Compared with the newest state seen so far (what a client shows):
    this.stateRevisionRepeats = 0;     // a state with the newest one's revision again
    this.stateRevisionBackwards = 0;   // a state older than the newest one
    this.staleFrames = 0;
    this.examples = [];
  }
  note(kind, detail) {
    if (this.examples.length < 10) this.examples.push({kind, ...detail});
  }
  ack(revision, seq) {
    if (revision <= this.lastAckRevision) {
      this.ackRevisionViolations++;
      this.note('ack_revision', {previous: this.lastAckRevision, revision, seq});
    }
    this.lastAckRevision = Math.max(this.lastAckRevision, revision);
    this.reply(seq);
  }
  reply(seq) {
    if (typeof seq !== 'number') return;
    if (seq <= this.lastReplySeq) {
      this.replySeqViolations++;
      this.note('reply_seq', {previous: this.lastReplySeq, seq});
    }
    this.lastReplySeq = Math.max(this.lastReplySeq, seq);
  }
  state(revision, by) {
    if (revision === this.lastStateRevision) {
      this.stateRevisionRepeats++;
      this.note('state_repeat', {revision, by});
    } else if (revision < this.lastStateRevision) {
      this.stateRevisionBackwards++;
      this.note('state_backwards', {previous: this.lastStateRevision, revision, by});
    }
    this.lastStateRevision = Math.max(this.lastStateRevision, revision);
  }
  frame(revision, preview) {
    const stale = revision < this.maxFrameRevision || (revision === this.maxFrameRevision && preview && this.maxFrameFull);
    if (stale) this.staleFrames++;
    if (revision > this.maxFrameRevision || (revision === this.maxFrameRevision && !preview)) {
      this.maxFrameRevision = revision;
      this.maxFrameFull = !preview;
    }
    return stale;
  }
  get stateRevisionViolations() {
    return this.stateRevisionRepeats + this.stateRevisionBackwards;
  }
}
