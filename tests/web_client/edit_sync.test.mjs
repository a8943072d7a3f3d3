// Unit tests of the page's edits (web_client/src/edit_sync.js) over a fake connection: request ids
// on every edit but moves, edits the schema would refuse never sent, placing pairs in either
// order, one move per constraint in flight with the moves made meanwhile merged, one gesture id
// per drag and per burst of nudges (one undo step), the local override kept until the server's
// state has the move, refusals shown. Run: node --test tests/web_client/. No npm packages.
import {test, describe} from 'node:test';
import assert from 'node:assert/strict';

import {Editor} from '../../web_client/src/editor.js';
import {EditSync, Gestures, NUDGE_BURST_MS} from '../../web_client/src/edit_sync.js';
import {PENDING_KEY} from '../../web_client/src/markers.js';
import {checkEdit} from '../../web_client/src/protocol.js';

/// A SessionConnection stand-in: request() records the message and returns a promise the test
/// settles with reply(i, ack) / fail(i, status, message).
class FakeConnection {
  constructor() {
    this.sent = [];
    this.connected = true;
  }
  request(msg) {
    return new Promise((resolve, reject) => this.sent.push({msg, resolve, reject}));
  }
  reply(i, ack) {
    this.sent[i].resolve({op: 'ack', ...ack});
  }
  fail(i, status, message) {
    const e = new Error(message);
    e.status = status;
    this.sent[i].reject(e);
  }
  get messages() {
    return this.sent.map((s) => s.msg);
  }
}

const tick = () => new Promise((r) => setImmediate(r));
const constraint = (id, x, y) => ({id, mesh: {vertex: Number(id.slice(1))}, image: [x, y]});
const stateOf = (constraints) => ({stickers: [{id: 's1', name: 'a', image: 'a'.repeat(64), mask: null, mode: 'auto', dbuffer: true, local_cull: true, cull_cos: 0.1, constraints}], next_id: 9});

function setup({constraints = [constraint('c1', 10, 10), constraint('c2', 20, 20)]} = {}) {
  const editor = new Editor();
  const conn = new FakeConnection();
  editor.conn = conn;
  editor.applyState(1, stateOf(constraints));
  let clock = 1000;
  const sync = new EditSync(editor, {tag: 'TAG', now: () => clock});
  const toasts = [];
  editor.signals.toast.add((text, kind) => toasts.push([text, kind]));
  return {editor, conn, sync, toasts, advance: (ms) => (clock += ms)};
}

describe('Gestures', () => {
  test('request ids TAG.rN and gesture ids TAG.N count separately', () => {
    const g = new Gestures('T');
    assert.equal(g.requestId(), 'T.r1');
    assert.equal(g.begin(), 'T.1');
    assert.equal(g.requestId(), 'T.r2');
    assert.equal(g.forMove(), 'T.1', 'a move belongs to the gesture begun');
    assert.equal(g.begin(), 'T.2');
  });

  test('a move without a gesture begins one', () => {
    const g = new Gestures('T');
    assert.equal(g.forMove(), 'T.1');
    assert.equal(g.forMove(), 'T.1');
  });

  test('nudges of one pair less than a second apart are one gesture; another pair, a pause or a drag start a new one', () => {
    const g = new Gestures('T');
    const a = g.forNudge('c1', 0);
    assert.equal(g.forNudge('c1', 500), a);
    assert.equal(g.forNudge('c1', 500 + NUDGE_BURST_MS - 1), a, 'measured from the last nudge, not the first');
    const b = g.forNudge('c1', 500 + 2 * NUDGE_BURST_MS);
    assert.notEqual(b, a, 'after a pause');
    const c = g.forNudge('c2', 500 + 2 * NUDGE_BURST_MS + 10);
    assert.notEqual(c, b, 'another pair');
    g.begin();  // a drag
    assert.notEqual(g.forNudge('c2', 500 + 2 * NUDGE_BURST_MS + 20), c, 'a drag ends the burst');
  });
});

describe('EditSync: sending', () => {
  test('every edit but a move gets a request id; moves get none (they are idempotent)', async () => {
    const {conn, sync} = setup();
    sync.send({op: 'undo'});
    sync.send({op: 'update_sticker', sticker: 's1', name: 'x'});
    sync.send({op: 'move_constraint', sticker: 's1', constraint: 'c1', image: [1, 2], drag: 'TAG.1'});
    assert.deepEqual(conn.messages.map((m) => m.request), ['TAG.r1', 'TAG.r2', undefined]);
    for (const m of conn.messages) assert.equal(checkEdit(m), null);
  });

  test('an ack is the editor\'s (latestRevision, edit time); a refusal is recorded and rejects with .status', async () => {
    const {editor, conn, sync} = setup();
    const acked = sync.send({op: 'undo'});
    conn.reply(0, {revision: 7});
    assert.equal((await acked).revision, 7);
    assert.equal(editor.latestRevision, 7);
    assert.deepEqual(editor.editTimes, [{revision: 7, sentAt: 1000}]);
    const refused = sync.send({op: 'redo'});
    conn.fail(1, 409, 'nothing to redo');
    await assert.rejects(refused, (e) => e.status === 409);
    assert.deepEqual(editor.stats.errors, [{status: 409, message: 'nothing to redo'}]);
  });

  test('an edit the schema would refuse is not sent: toasted, rejected without .status', async () => {
    const {conn, sync, toasts} = setup();
    await assert.rejects(sync.send({op: 'update_sticker', sticker: 's1', cull_cos: 2}), (e) => e.status === undefined);
    assert.equal(conn.sent.length, 0);
    assert.match(toasts[0][0], /^Not sent: cull_cos/);
  });

  test('sendOrToast: the server\'s refusal is toasted as "what: why" and resolves null', async () => {
    const {conn, sync, toasts} = setup();
    const p = sync.sendOrToast({op: 'remove_sticker', sticker: 's1'}, 'Not deleted');
    conn.fail(0, 404, 'no sticker s1');
    assert.equal(await p, null);
    assert.deepEqual(toasts, [['Not deleted: no sticker s1', 'error']]);
  });

  test('undo and redo: "nothing to" on 409 as information', async () => {
    const {conn, sync, toasts} = setup();
    const u = sync.undo();
    conn.fail(0, 409, 'nothing to undo');
    await u;
    const r = sync.redo();
    conn.fail(1, 500, 'boom');
    await r;
    assert.deepEqual(toasts, [['Nothing to undo.', 'info'], ['Redo: boom', 'info']]);
  });
});

describe('EditSync: placing pairs', () => {
  test('model then photo: one add_constraint with both ends (photo rounded to 1/100 px)', async () => {
    const {editor, conn, sync} = setup();
    sync.placeMeshEnd({face: 3, bary: [0.2, 0.3, 0.5]});
    assert.deepEqual(editor.pending, {mesh: {face: 3, bary: [0.2, 0.3, 0.5]}});
    assert.equal(conn.sent.length, 0);
    sync.placeImageEnd([12.3456, 7.891]);
    assert.equal(conn.sent.length, 1);
    assert.deepEqual(conn.messages[0], {op: 'add_constraint', sticker: 's1', mesh: {face: 3, bary: [0.2, 0.3, 0.5]}, image: [12.35, 7.89], request: 'TAG.r1'});
    assert.equal(editor.pending.sending, true);
  });

  test('photo then model works the same; a second click on the same view moves the pending end', () => {
    const {editor, conn, sync} = setup();
    sync.placeImageEnd([1, 1]);
    sync.placeImageEnd([2, 2]);
    assert.deepEqual(editor.pending, {image: [2, 2]});
    sync.placeMeshEnd({vertex: 4});
    assert.deepEqual(conn.messages[0].image, [2, 2]);
    assert.deepEqual(conn.messages[0].mesh, {vertex: 4});
  });

  test('the new pair is selected: at the ack when the state has it, else when the state comes', async () => {
    const {editor, conn, sync} = setup();
    sync.placeMeshEnd({vertex: 4});
    const p = sync.placeImageEnd([5, 5]);
    conn.reply(0, {revision: 2, created: 'c3'});
    await p;
    assert.equal(editor.pending.created, 'c3', 'the state is not there yet');
    editor.applyState(2, stateOf([constraint('c1', 10, 10), constraint('c2', 20, 20), constraint('c3', 5, 5)]));
    assert.equal(editor.pending, null);
    assert.equal(editor.selectedConstraint, 'c3');
    // State first, then the ack.
    sync.placeMeshEnd({vertex: 6});
    const q = sync.placeImageEnd([6, 6]);
    editor.applyState(3, stateOf([constraint('c1', 10, 10), constraint('c4', 6, 6)]));
    conn.reply(1, {revision: 3, created: 'c4'});
    await q;
    assert.equal(editor.pending, null);
    assert.equal(editor.selectedConstraint, 'c4');
  });

  test('a refused pair is dropped with the server\'s reason', async () => {
    const {editor, conn, sync, toasts} = setup();
    sync.placeMeshEnd({vertex: 4});
    const p = sync.placeImageEnd([5, 5]);
    conn.fail(0, 422, 'face 99 is not in the mesh');
    await p;
    assert.equal(editor.pending, null);
    assert.deepEqual(toasts, [['Constraint not added: face 99 is not in the mesh', 'error']]);
  });

  test('nothing is placed without a sticker (said so) or without a state', () => {
    const {editor, conn, sync, toasts} = setup();
    editor.applyState(2, {stickers: [], next_id: 1});
    sync.placeMeshEnd({vertex: 1});
    assert.equal(editor.pending, null);
    assert.match(toasts[0][0], /Add a photo first/);
    const fresh = new EditSync(new Editor(), {tag: 'T'});
    fresh.placeMeshEnd({vertex: 1});
    assert.equal(fresh.editor.pending, null);
    assert.equal(conn.sent.length, 0);
  });

  test('Delete cancels the pair being placed first, then deletes the selected pair', async () => {
    const {editor, conn, sync} = setup();
    sync.placeMeshEnd({vertex: 4});
    sync.deleteSelected();
    assert.equal(editor.pending, null);
    assert.equal(conn.sent.length, 0);
    editor.selectConstraint('c2');
    sync.deleteSelected();
    assert.equal(editor.selectedConstraint, null);
    assert.deepEqual(conn.messages[0], {op: 'delete_constraint', sticker: 's1', constraint: 'c2', request: 'TAG.r1'});
    sync.deleteSelected();  // nothing selected
    assert.equal(conn.sent.length, 1);
  });
});

describe('EditSync: drags', () => {
  test('one move per constraint in flight; the moves made meanwhile are merged into the next', async () => {
    const {editor, conn, sync} = setup();
    sync.startGesture('c1');
    assert.equal(editor.selectedConstraint, 'c1', 'a press selects the pair');
    sync.dragEnd('c1', {image: [11, 11]});
    sync.dragEnd('c1', {image: [12, 12]});
    sync.dragEnd('c1', {image: [13.456, 13]});
    assert.equal(conn.sent.length, 1, 'the first is in flight: the others wait');
    assert.deepEqual(editor.overrides.get('s1/c1').image, [13.456, 13], 'shown at once');
    conn.reply(0, {revision: 2});
    await tick();
    assert.equal(conn.sent.length, 2);
    assert.deepEqual(conn.messages[1], {op: 'move_constraint', sticker: 's1', constraint: 'c1', image: [13.46, 13], drag: 'TAG.1'});
    assert.equal(conn.messages[0].drag, 'TAG.1', 'one gesture: one undo step');
    // Another constraint has its own queue.
    sync.dragEnd('c2', {mesh: {vertex: 8}});
    assert.equal(conn.sent.length, 3);
  });

  test('the override stays until the server\'s state reaches the last acknowledged move', async () => {
    const {editor, conn, sync} = setup();
    sync.startGesture('c1');
    sync.dragEnd('c1', {image: [40, 40]});
    conn.reply(0, {revision: 5});
    await tick();
    assert.ok(editor.overrides.has('s1/c1'), 'acknowledged, but the state shown is older');
    assert.equal(editor.busy(), true);
    editor.applyState(5, stateOf([constraint('c1', 40, 40), constraint('c2', 20, 20)]));
    assert.ok(!editor.overrides.has('s1/c1') && !editor.drags.has('s1/c1'));
  });

  test('when the state came before the ack, the override goes at the ack', async () => {
    const {editor, conn, sync} = setup();
    let changes = 0;
    editor.signals.overridesChanged.add(() => changes++);
    sync.startGesture('c1');
    sync.dragEnd('c1', {image: [40, 40]});
    editor.applyState(5, stateOf([constraint('c1', 40, 40), constraint('c2', 20, 20)]));
    assert.ok(editor.overrides.has('s1/c1'), 'still in flight');
    conn.reply(0, {revision: 5});
    await tick();
    assert.ok(!editor.overrides.has('s1/c1'));
    assert.equal(changes, 2, 'the move, then the drop');
  });

  test('a refused move drops the override and says why', async () => {
    const {editor, conn, sync, toasts} = setup();
    sync.startGesture('c1');
    sync.dragEnd('c1', {image: [40, 40]});
    conn.fail(0, 404, 'no constraint c1');
    await tick();
    assert.ok(!editor.overrides.has('s1/c1'));
    assert.deepEqual(toasts, [['Move refused: no constraint c1', 'error']]);
  });

  test('each press on a marker is a new gesture; the pair being placed is never dragged', async () => {
    const {conn, sync} = setup();
    sync.startGesture('c1');
    sync.dragEnd('c1', {image: [1, 1]});
    conn.reply(0, {revision: 2});
    await tick();
    sync.startGesture('c1');
    sync.dragEnd('c1', {image: [2, 2]});
    assert.deepEqual(conn.messages.map((m) => m.drag), ['TAG.1', 'TAG.2']);
    sync.dragEnd(PENDING_KEY, {image: [3, 3]});
    assert.equal(conn.sent.length, 2);
  });

  test('arrow-key nudges move the selected pair\'s photo point; a burst is one gesture', async () => {
    const {editor, conn, sync, advance} = setup();
    sync.nudge(1, 0);  // nothing selected
    assert.equal(conn.sent.length, 0);
    editor.selectConstraint('c2');
    sync.nudge(1, 0);
    assert.deepEqual(conn.messages[0].image, [21, 20]);
    conn.reply(0, {revision: 2});
    await tick();
    advance(200);
    sync.nudge(0, 10);
    assert.deepEqual(conn.messages[1].image, [21, 30], 'from the local position, not the server\'s');
    assert.equal(conn.messages[1].drag, conn.messages[0].drag, 'one undo step');
    conn.reply(1, {revision: 3});
    await tick();
    advance(NUDGE_BURST_MS + 1);
    sync.nudge(-1, 0);
    assert.notEqual(conn.messages[2].drag, conn.messages[0].drag, 'a pause ends the burst');
  });
});
