// Unit tests of the editor state and its signals (web_client/src/signal.js, editor.js): what each
// change signals, the selection rules that follow a server state, the revision gates of hello,
// the frame statistics and latency, the minimum constraint counts (the server's when its hello
// says). Run: node --test tests/web_client/ (ctest -R web_client.editor_unit). No npm packages.
import {test, describe} from 'node:test';
import assert from 'node:assert/strict';

import {Signal, signalSet} from '../../web_client/src/signal.js';
import {Editor, SIGNALS, FALLBACK_MIN_CONSTRAINTS, minConstraints} from '../../web_client/src/editor.js';
import {FORMAT_JPEG, FORMAT_PNG, MODES} from '../../web_client/src/protocol.js';

// ---------------------------------------------------------------------------------------------
// Fixtures

const constraint = (id, x = 10, y = 20) => ({id, mesh: {vertex: Number(id.slice(1))}, image: [x, y]});
const sticker = (id, constraints = [], extra = {}) => ({id, name: id, image: 'a'.repeat(64), mask: null, mode: 'auto', dbuffer: true, local_cull: true, cull_cos: 0.1, constraints, ...extra});
const stateOf = (...stickers) => ({stickers, next_id: 99});
const hello = (revision, state, extra = {}) => ({op: 'hello', session: 'S', id: 'S', revision, state, mesh: {asset: 'm', vertices: 10, faces: 4}, atlas: {width: 8, height: 8, charts: 1, generated: true}, ...extra});

/// Records every dispatch of every signal of an editor: [[name, ...args]].
function record(editor) {
  const log = [];
  for (const name of SIGNALS) editor.signals[name].add((...args) => log.push([name, ...args]));
  return log;
}
const names = (log) => log.map(([name]) => name);

// ---------------------------------------------------------------------------------------------

describe('Signal', () => {
  test('dispatch calls every listener in the order added, with the arguments', () => {
    const s = new Signal();
    const calls = [];
    s.add((a, b) => calls.push(['first', a, b]));
    s.add((a, b) => calls.push(['second', a, b]));
    s.dispatch(1, 'x');
    assert.deepEqual(calls, [['first', 1, 'x'], ['second', 1, 'x']]);
  });

  test('a listener is added once; remove() takes it off; size counts them', () => {
    const s = new Signal();
    let n = 0;
    const fn = () => n++;
    assert.equal(s.add(fn), fn);
    s.add(fn);
    assert.equal(s.size, 1);
    s.dispatch();
    assert.equal(n, 1);
    s.remove(fn);
    s.remove(fn);  // again: nothing
    s.dispatch();
    assert.equal(n, 1);
    assert.equal(s.size, 0);
    assert.throws(() => s.add('not a function'), TypeError);
  });

  test('listeners added or removed during a dispatch count from the next one', () => {
    const s = new Signal();
    const calls = [];
    const late = () => calls.push('late');
    const second = () => calls.push('second');
    s.add(() => {
      calls.push('first');
      s.add(late);
      s.remove(second);
    });
    s.add(second);
    s.dispatch();
    assert.deepEqual(calls, ['first', 'second']);
    s.dispatch();
    assert.deepEqual(calls, ['first', 'second', 'first', 'late']);
  });

  test('signalSet makes one frozen Signal per name', () => {
    const set = signalSet(['a', 'b']);
    assert.ok(set.a instanceof Signal && set.b instanceof Signal && set.a !== set.b);
    assert.throws(() => (set.c = new Signal()), TypeError);
  });
});

describe('Editor: fields and signals', () => {
  test('every field is declared in the constructor: the editor is sealed', () => {
    const e = new Editor();
    assert.ok(Object.isSealed(e));
    assert.throws(() => (e.somethingNew = 1), TypeError);
    const before = Object.keys(e).sort();
    // Everything the page does to the editor keeps its shape.
    e.beginSession('S');
    e.applyHello(hello(1, stateOf(sticker('s1', [constraint('c1')]))));
    e.acknowledge(2, 0);
    e.showFrame({revision: 2, preview: false, format: FORMAT_PNG, width: 8, height: 8, info: {seconds: 0.01}}, {width: 8, height: 8}, 5);
    e.setMesh('m', new Int32Array(12));
    e.setMapping({revision: 2, sticker: 's1', vertices: [], distanceSum: []});
    e.selectConstraint('c1');
    e.setPending({mesh: {vertex: 1}});
    e.setOverride('s1/c1', {image: [1, 2]});
    e.setView({shading: 'heat', imageTab: 'atlas', showWire: true, showMarkers: false});
    e.setBanner('b');
    e.setProgress('p', 0.5);
    e.setConnection('open', 'connected');
    assert.deepEqual(Object.keys(e).sort(), before);
  });

  test('the signals are the documented ones', () => {
    const e = new Editor();
    assert.deepEqual(Object.keys(e.signals), SIGNALS);
    for (const name of ['stateChanged', 'selectionChanged', 'frameShown']) assert.ok(SIGNALS.includes(name), name);
  });

  test('beginSession resets the session, keeps the view options, and signals sessionChanged', () => {
    const e = new Editor({token: 't'});
    e.setView({shading: 'heat'});
    e.applyState(3, stateOf(sticker('s1')));
    e.stats.lastLatencyMs = 12;
    const log = record(e);
    e.beginSession('other');
    assert.deepEqual(log, [['sessionChanged', 'other']]);
    assert.equal(e.sessionId, 'other');
    assert.equal(e.state, null);
    assert.equal(e.selectedSticker, null);
    assert.equal(e.stateGate.revision, -1);
    assert.equal(e.stats.lastLatencyMs, null);
    assert.equal(e.shading, 'heat');
    assert.equal(e.token, 't');
  });

  test('setView signals only the options that changed, once', () => {
    const e = new Editor();
    const log = record(e);
    e.setView({shading: 'texture', showMarkers: true});  // the defaults: nothing changes
    assert.deepEqual(log, []);
    e.setView({shading: 'heat', showWire: true, imageTab: 'photo'});
    assert.deepEqual(log, [['viewChanged', ['shading', 'showWire']]]);
    assert.equal(e.shading, 'heat');
    assert.equal(e.showWire, true);
  });

  test('messages: toast, banner and progress are signals with what to show', () => {
    const e = new Editor();
    const log = record(e);
    e.toast('oops');
    e.toast('fyi', 'info');
    e.setBanner('lost');
    e.setBanner(null);
    e.setProgress('Building', 0.25);
    e.setProgress(null);
    assert.deepEqual(log, [['toast', 'oops', 'error'], ['toast', 'fyi', 'info'], ['bannerChanged', 'lost'], ['bannerChanged', null],
                           ['progressChanged', {text: 'Building', fraction: 0.25}], ['progressChanged', null]]);
    assert.equal(e.progress, null);
  });
});

describe('Editor: server states and the selection', () => {
  test('a state is taken unless older than the one shown, and signals stateChanged', () => {
    const e = new Editor();
    const log = record(e);
    assert.equal(e.applyState(2, stateOf(sticker('s1'))), true);
    assert.equal(e.applyState(1, stateOf()), false);
    assert.equal(e.state.stickers.length, 1);
    assert.equal(e.applyState(2, stateOf(sticker('s1'), sticker('s2'))), true);  // the same revision again (a hello)
    assert.deepEqual(names(log), ['stateChanged', 'stateChanged']);
    assert.equal(e.latestRevision, 2);
  });

  test('without a selection (or when it is gone) the top sticker (painted last) is selected', () => {
    const e = new Editor();
    e.applyState(1, stateOf(sticker('s1'), sticker('s2')));
    assert.equal(e.selectedSticker, 's2');
    e.selectSticker('s1');
    e.selectConstraint('c9');
    e.setMapping({revision: 1, sticker: 's1'});
    e.mappingGate.offer(1);
    e.applyState(2, stateOf(sticker('s2'), sticker('s3')));
    assert.equal(e.selectedSticker, 's3');
    assert.equal(e.selectedConstraint, null);
    assert.equal(e.mapping, null, 'the mapping of another sticker is forgotten');
    assert.equal(e.mappingGate.revision, -1);
    e.applyState(3, stateOf());
    assert.equal(e.selectedSticker, null);
  });

  test('a sticker just added is selected once a state has it (selectWhenPresent)', () => {
    const e = new Editor();
    e.applyState(1, stateOf(sticker('s1')));
    e.selectWhenPresent('s2');
    assert.equal(e.selectedSticker, 's1', 'not there yet');
    assert.equal(e.pendingSelect, 's2');
    e.applyState(2, stateOf(sticker('s2'), sticker('s1')));
    assert.equal(e.selectedSticker, 's2', 'not the top one: the one just added');
    assert.equal(e.pendingSelect, null);
    // Already there: selected at once.
    const log = record(e);
    e.selectWhenPresent('s1');
    assert.equal(e.selectedSticker, 's1');
    assert.deepEqual(log, [['selectionChanged', {sticker: true}]]);
  });

  test('a pair just placed is selected once the state has it; a deleted pair is deselected', () => {
    const e = new Editor();
    e.applyState(1, stateOf(sticker('s1', [constraint('c1')])));
    e.setPending({mesh: {vertex: 1}, image: [1, 1], sending: true, created: 'c2'});
    e.applyState(2, stateOf(sticker('s1', [constraint('c1')])));
    assert.ok(e.pending, 'still being placed');
    e.applyState(3, stateOf(sticker('s1', [constraint('c1'), constraint('c2')])));
    assert.equal(e.pending, null);
    assert.equal(e.selectedConstraint, 'c2');
    e.applyState(4, stateOf(sticker('s1', [constraint('c1')])));
    assert.equal(e.selectedConstraint, null);
  });

  test('selecting: sticker (clears pair, pending and mapping), pair (clears pending), placing (clears pair), Esc', () => {
    const e = new Editor();
    e.applyState(1, stateOf(sticker('s1', [constraint('c1')]), sticker('s2')));
    const log = record(e);
    e.selectSticker('s2');  // already selected: nothing
    assert.deepEqual(log, []);
    e.selectConstraint('c1');
    e.setPending({mesh: {vertex: 3}});
    assert.equal(e.selectedConstraint, null, 'placing a pair deselects the selected one');
    e.selectConstraint('c1');
    assert.equal(e.pending, null, 'selecting a pair drops the one being placed');
    e.setMapping({revision: 1, sticker: 's2'});
    e.selectSticker('s1');
    assert.equal(e.selectedConstraint, null);
    assert.equal(e.mapping, null);
    e.setPending({image: [1, 2]});
    e.cancelPending();
    assert.equal(e.pending, null);
    assert.deepEqual(names(log), ['selectionChanged', 'selectionChanged', 'selectionChanged', 'mappingChanged', 'selectionChanged', 'selectionChanged', 'selectionChanged']);
    assert.deepEqual(log.filter(([n]) => n === 'selectionChanged').map(([, a]) => a.sticker), [false, false, false, true, false, false]);
  });

  test('local drags: constraintsOf shows them; a state at or past the last ack drops them', () => {
    const e = new Editor();
    e.applyState(1, stateOf(sticker('s1', [constraint('c1', 5, 5), constraint('c2', 7, 7)])));
    const log = record(e);
    e.setOverride('s1/c1', {image: [50, 60], drag: 'g'});
    assert.deepEqual(names(log), ['overridesChanged']);
    assert.deepEqual(e.constraintsOf(e.currentSticker()).map((c) => c.image), [[50, 60], [7, 7]]);
    e.drags.set('s1/c1', {inflight: false, latest: null, ackRevision: 3});
    e.applyState(2, stateOf(sticker('s1', [constraint('c1', 5, 5), constraint('c2', 7, 7)])));
    assert.ok(e.overrides.has('s1/c1'), 'the state is behind the acknowledged move');
    e.drags.get('s1/c1').inflight = true;
    e.applyState(3, stateOf(sticker('s1', [constraint('c1', 50, 60), constraint('c2', 7, 7)])));
    assert.ok(e.overrides.has('s1/c1'), 'a move is still in flight');
    e.drags.get('s1/c1').inflight = false;
    e.applyState(4, stateOf(sticker('s1', [constraint('c1', 50, 60), constraint('c2', 7, 7)])));
    assert.ok(!e.overrides.has('s1/c1') && !e.drags.has('s1/c1'), 'the server has it now');
    e.setOverride('s1/c2', {image: [1, 1]});
    e.drags.set('s1/c2', {inflight: false, latest: null, ackRevision: 9});
    e.dropDrag('s1/c2');
    assert.ok(!e.overrides.has('s1/c2') && !e.drags.has('s1/c2'));
  });

  test('hello: its state is taken even below the state shown; one behind the frame shown resets the gates', () => {
    const e = new Editor();
    e.applyHello(hello(5, stateOf(sticker('s1'))));
    e.frameGate.accept(5, false);
    e.applyState(6, stateOf(sticker('s1'), sticker('s2')));
    // A reconnect to the same store: the hello is at the revision shown or newer.
    e.applyHello(hello(6, stateOf(sticker('s1'), sticker('s2'))));
    assert.equal(e.frameGate.revision, 5, 'the frame gate stays');
    // The server lost its store: revision 2 < the frame shown.
    e.applyHello(hello(2, stateOf(sticker('s9'))));
    assert.equal(e.frameGate.revision, -1);
    assert.equal(e.stateGate.revision, 2);
    assert.equal(e.state.stickers[0].id, 's9');
    assert.equal(e.selectedSticker, 's9');
    // Older states of the lost store are not taken over the hello's.
    assert.equal(e.applyState(1, stateOf()), false);
  });

  test('busy: moves in flight, frames behind the edits, or a preview on screen', () => {
    const e = new Editor();
    assert.equal(e.busy(), false, 'nothing to show');
    e.applyState(1, stateOf(sticker('s1')));
    assert.equal(e.busy(), true, 'no frame yet');
    e.frameGate.accept(1, true);
    assert.equal(e.busy(), true, 'only a preview');
    e.frameGate.accept(1, false);
    assert.equal(e.busy(), false);
    e.acknowledge(2, 0);
    assert.equal(e.busy(), true, 'an edit not painted yet');
    e.frameGate.accept(2, false);
    e.drags.set('s1/c1', {inflight: true, latest: null, ackRevision: -1});
    assert.equal(e.busy(), true, 'a drag');
    e.drags.clear();
    assert.equal(e.busy(), false);
  });
});

describe('Editor: frames and acknowledgements', () => {
  const frame = (revision, preview, info = {}) => ({revision, preview, format: preview ? FORMAT_JPEG : FORMAT_PNG, width: 16, height: 8, info: {seconds: 0.02, ...info}});

  test('acknowledge: latestRevision and the edit times, signalled', () => {
    const e = new Editor();
    const log = record(e);
    e.acknowledge(4, 100);
    e.acknowledge(3, 110);  // acks can come in any order: latestRevision only grows
    assert.equal(e.latestRevision, 4);
    assert.deepEqual(e.editTimes, [{revision: 4, sentAt: 100}, {revision: 3, sentAt: 110}]);
    assert.deepEqual(log, [['editAcknowledged', 4], ['editAcknowledged', 3]]);
    for (let i = 0; i < 300; i++) e.acknowledge(10 + i, i);
    assert.equal(e.editTimes.length, 200, 'bounded');
  });

  test('showFrame: the atlas, stats, per-sticker problems and modes, the latency from the newest edit shown', () => {
    const e = new Editor();
    e.acknowledge(1, 1000);
    e.acknowledge(2, 1100);
    e.acknowledge(3, 1200);
    const log = record(e);
    const bitmap = {width: 16, height: 8};
    const f = frame(2, true, {unpainted: [{sticker: 's1', problem: 'too few pairs'}], mappings: [{sticker: 's2', mode: 'affine', residuals: {c1: 1}}]});
    e.showFrame(f, bitmap, 1150);
    assert.deepEqual(log, [['frameShown', f]]);
    assert.equal(e.atlasImage, bitmap);
    assert.equal(e.atlasPreview, true);
    assert.equal(e.stats.lastLatencyMs, 50, 'from the edit of revision 2');
    assert.deepEqual(e.editTimes.map((t) => t.revision), [2, 3], 'revision 2 stays for its full frame');
    assert.equal(e.unpainted.get('s1'), 'too few pairs');
    assert.equal(e.mappingInfo.get('s2').mode, 'affine');
    assert.deepEqual(e.stats.lastFrame, {revision: 2, preview: true, format: 'jpeg', width: 16, height: 8, seconds: 0.02});
    e.showFrame(frame(2, false), bitmap, 1180);
    assert.equal(e.stats.lastLatencyMs, 80);
    assert.equal(e.unpainted.size, 0, 'each frame says it anew');
    assert.deepEqual([e.stats.framesShown, e.stats.previewsShown, e.stats.fullShown], [2, 1, 1]);
    assert.deepEqual(e.stats.frameLog.map((l) => [l.revision, l.preview, l.paintMs, l.latencyMs]), [[2, true, 20, 50], [2, false, 20, 80]]);
    e.dropFrame();
    assert.equal(e.stats.framesDropped, 1);
    for (let i = 0; i < 150; i++) e.showFrame(frame(10 + i, false), bitmap, 0);
    assert.equal(e.stats.frameLog.length, 100, 'bounded');
  });
});

describe('minimum constraint counts', () => {
  test('from the server\'s hello when it lists them', () => {
    const h = hello(1, stateOf(), {modes: {'affine': {min_constraints: 4}, 'global-perspective': {min_constraints: 7}}});
    assert.equal(minConstraints('affine', h), 4);
    assert.equal(minConstraints('global-perspective', h), 7);
    assert.equal(minConstraints('similarity', h), 3, 'a mode the hello does not list: the fallback');
    const e = new Editor();
    e.applyHello(h);
    assert.equal(e.minConstraints('affine'), 4);
  });

  test('the fallback (a hello without "modes") is core/mapping minimumConstraints: 6 for global-perspective, 3 else', () => {
    for (const mode of MODES) assert.equal(minConstraints(mode, hello(1, stateOf())), mode === 'global-perspective' ? 6 : 3, mode);
    assert.equal(minConstraints('auto', null), 3);
    assert.equal(FALLBACK_MIN_CONSTRAINTS['global-perspective'], 6);
    assert.equal(minConstraints('affine', {modes: {affine: {min_constraints: 'x'}}}), 3, 'not a count: ignored');
  });
});
