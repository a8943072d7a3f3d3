// Edits from the page to the server: request ids, placing pairs, drags (one move per constraint in
// flight, the moves made meanwhile merged into the next), gestures (the moves of one drag, or of a
// burst of arrow-key nudges, carry one "drag" id: one undo step on the server), delete, undo and
// redo. Sending, matching replies by seq, keeping edits while offline and resending the requests
// in flight after a reconnect is protocol.js's SessionConnection (editor.conn). No DOM: runs in
// node too (tests/web_client/edit_sync.test.mjs).
import {checkEdit, edits} from './protocol.js';
import {Editor} from './editor.js';
import {PENDING_KEY} from './markers.js';

/// Arrow-key nudges of one pair less than this apart (ms) are one gesture (one undo step).
export const NUDGE_BURST_MS = 1000;

/// A random tag per page load: request and drag ids start with it, so a reloaded page or a
/// collaborator never continues this page's gestures or reuses its request ids.
export function randomTag() {
  return Math.random().toString(36).slice(2, 10);
}

/// The page's ids: request ids `TAG.rN` (every edit but a move: the server answers a resent one
/// with its first answer instead of applying it twice) and gesture ids `TAG.N` (the "drag" of
/// move_constraint: the server merges successive moves of one constraint with the same id into
/// one undo step).
export class Gestures {
  constructor(tag) {
    this.tag = tag;
    this.requests = 0;   // request ids handed out
    this.count = 0;      // gesture ids handed out
    this.current = null; // the gesture the next move belongs to
    this.lastNudge = null; // {constraint, at}: the last arrow-key nudge
  }

  requestId() {
    return `${this.tag}.r${++this.requests}`;
  }

  /// A press on a marker: a new gesture (and the end of a nudge burst).
  begin() {
    this.current = `${this.tag}.${++this.count}`;
    this.lastNudge = null;
    return this.current;
  }

  /// The gesture of a move: the current one, or a new one when none was begun.
  forMove() {
    return this.current ?? this.begin();
  }

  /// The gesture of a nudge of `constraint` at `now` (ms): the burst's when the last nudge was of
  /// the same pair less than NUDGE_BURST_MS before, else a new one.
  forNudge(constraint, now) {
    const last = this.lastNudge;
    if (!(last && last.constraint === constraint && now - last.at < NUDGE_BURST_MS)) this.begin();
    this.lastNudge = {constraint, at: now};
    return this.current;
  }
}

const round2 = (x) => Math.round(x * 100) / 100;

export class EditSync {
  /// `tag`: the page's random tag; `now`: the clock for latencies and nudge bursts (ms).
  constructor(editor, {tag = randomTag(), now = () => performance.now()} = {}) {
    this.editor = editor;
    this.now = now;
    this.gestures = new Gestures(tag);
  }

  /// Sends an edit (a request id added to all but moves) after checking it as the schema would;
  /// resolves with the ack, rejects with the server's error (.status) or the check's problem
  /// (toasted here; no .status).
  send(edit) {
    const e = this.editor;
    if (edit.op !== 'move_constraint') edit = {...edit, request: this.gestures.requestId()};
    const problem = checkEdit(edit);
    if (problem) {
      e.toast(`Not sent: ${problem}`);
      return Promise.reject(new Error(problem));
    }
    if (!e.conn) return Promise.reject(new Error('no session'));
    const sentAt = this.now();
    return e.conn.request(edit).then(
      (ack) => {
        e.acknowledge(ack.revision, sentAt);
        return ack;
      },
      (err) => {
        e.stats.errors.push({status: err.status, message: err.message});
        throw err;
      });
  }

  /// send(), the server's refusal toasted as `what: why`; resolves with the ack or null.
  sendOrToast(edit, what) {
    return this.send(edit).catch((err) => {
      if (err.status !== undefined) this.editor.toast(`${what}: ${err.message}`);
      return null;
    });
  }

  // -------------------------------------------------------------------------------------------
  // Placing pairs: a click on the model and one on the photo, in either order.

  placeMeshEnd(point) {
    if (!this.canPlace()) return;
    const p = this.editor.pending;
    if (p?.image && !p.mesh) return this.addPair(point, p.image);
    this.editor.setPending({mesh: point});
  }

  placeImageEnd(q) {
    if (!this.canPlace()) return;
    const p = this.editor.pending;
    if (p?.mesh && !p.image) return this.addPair(p.mesh, q);
    this.editor.setPending({image: q});
  }

  canPlace() {
    const e = this.editor;
    if (!e.state) return false;
    if (!e.currentSticker()) {
      e.toast('Add a photo first (Add photo…): constraints belong to a sticker.', 'info');
      return false;
    }
    return true;
  }

  /// Sends the pair; it stays shown as being placed until the state has it, then it is selected.
  addPair(mesh, image) {
    const e = this.editor;
    const sticker = e.selectedSticker;
    e.setPending({mesh, image, sending: true});
    return this.send(edits.addConstraint(sticker, mesh, image.map(round2))).then(
      (ack) => {
        if (!e.pending?.sending) return;
        // The state with the new constraint may have come first.
        if (e.currentSticker()?.constraints.some((c) => c.id === ack.created)) e.selectConstraint(ack.created);
        else e.pending.created = ack.created;
      },
      (err) => {
        e.setPending(null);
        if (err.status !== undefined) e.toast(`Constraint not added: ${err.message}`);
      });
  }

  // -------------------------------------------------------------------------------------------
  // Drags and nudges

  /// A press on a marker: selects the pair and starts a gesture whose moves are one undo step.
  startGesture(constraint) {
    this.editor.selectConstraint(constraint);
    this.gestures.begin();
  }

  /// A drag moved `constraint`'s end ({mesh} or {image}) of the selected sticker: shown at once,
  /// sent when no move of it is in flight, else merged into the next move.
  dragEnd(constraint, fields, drag = this.gestures.forMove()) {
    const e = this.editor;
    const sticker = e.selectedSticker;
    if (!sticker || constraint === PENDING_KEY) return;
    fields = {...fields, drag};
    const key = Editor.dragKey(sticker, constraint);
    let d = e.drags.get(key);
    if (!d) e.drags.set(key, (d = {inflight: false, latest: null, ackRevision: -1}));
    d.latest = {...d.latest, ...fields};
    e.setOverride(key, fields);
    if (!d.inflight) this.flushDrag(sticker, constraint, key, d);
  }

  // One move per constraint in flight; moves made meanwhile are merged into the next one. Once
  // the last is acknowledged and the state shown has reached its revision, the override goes.
  flushDrag(sticker, constraint, key, d) {
    const e = this.editor;
    const fields = d.latest;
    d.latest = null;
    d.inflight = true;
    if (fields.image) fields.image = fields.image.map(round2);
    return this.send(edits.moveConstraint(sticker, constraint, fields)).then(
      (ack) => {
        d.ackRevision = Math.max(d.ackRevision, ack.revision);
      },
      (err) => {
        if (err.status !== undefined) e.toast(`Move refused: ${err.message}`);
        d.latest = null;
        e.overrides.delete(key);
      }).finally(() => {
      d.inflight = false;
      if (d.latest) return this.flushDrag(sticker, constraint, key, d);
      if (d.ackRevision <= e.stateGate.revision) e.dropDrag(key);
    });
  }

  /// Moves the selected pair's photo point by (dx, dy) pixels; a burst of nudges on one pair is
  /// one undo step, like a drag.
  nudge(dx, dy) {
    const e = this.editor;
    const sticker = e.currentSticker();
    const c = sticker && e.constraintsOf(sticker).find((x) => x.id === e.selectedConstraint);
    if (!c) return;
    this.dragEnd(c.id, {image: [c.image[0] + dx, c.image[1] + dy]}, this.gestures.forNudge(c.id, this.now()));
  }

  // -------------------------------------------------------------------------------------------
  // Delete, undo, redo

  /// Delete / Backspace: cancels the pair being placed, else deletes the selected pair.
  deleteSelected() {
    const e = this.editor;
    if (e.pending) return e.cancelPending();
    if (!e.selectedConstraint || !e.selectedSticker) return;
    const c = e.selectedConstraint;
    e.selectConstraint(null);
    return this.sendOrToast(edits.deleteConstraint(e.selectedSticker, c), 'Delete refused');
  }

  undo() {
    return this.send(edits.undo()).catch((err) => err.status !== undefined && this.editor.toast(err.status === 409 ? 'Nothing to undo.' : `Undo: ${err.message}`, 'info'));
  }

  redo() {
    return this.send(edits.redo()).catch((err) => err.status !== undefined && this.editor.toast(err.status === 409 ? 'Nothing to redo.' : `Redo: ${err.message}`, 'info'));
  }
}
