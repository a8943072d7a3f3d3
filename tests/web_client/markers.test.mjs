// Unit tests of the markers both views share (web_client/src/markers.js): pair i is marker i + 1
// in the same colour, local drags applied, the selected, flagged and pending ones; hit-testing;
// both views kept in step through the editor's signals; and the 2D image view never imports
// three.js. Run: node --test tests/web_client/. No npm packages.
import {test, describe} from 'node:test';
import assert from 'node:assert/strict';
import {readFileSync} from 'node:fs';
import {dirname, join, resolve} from 'node:path';
import {fileURLToPath} from 'node:url';

import {Editor} from '../../web_client/src/editor.js';
import {MARKER_HIT_PX, PENDING_KEY, bindMarkers, buildMarkers, drawMarker, nearestMarker} from '../../web_client/src/markers.js';
import {pairColor} from '../../web_client/src/colors.js';

const src = join(dirname(fileURLToPath(import.meta.url)), '..', '..', 'web_client', 'src');
const constraint = (id, x, y) => ({id, mesh: {vertex: Number(id.slice(1))}, image: [x, y]});
const sticker = (id, constraints) => ({id, name: id, image: 'a'.repeat(64), mask: null, mode: 'auto', dbuffer: true, local_cull: true, cull_cos: 0.1, constraints});

function editorWith(constraints) {
  const e = new Editor();
  e.applyState(1, {stickers: [sticker('s1', constraints)], next_id: 9});
  return e;
}

describe('buildMarkers', () => {
  test('pair i is marker i + 1 in pairColor(i), with both ends and the local drags applied', () => {
    const e = editorWith([constraint('c1', 1, 2), constraint('c7', 3, 4)]);
    e.setOverride('s1/c7', {image: [30, 40]});
    const m = buildMarkers(e);
    assert.deepEqual(m.map((x) => [x.key, x.label, x.color, x.image]), [['c1', '1', pairColor(0), [1, 2]], ['c7', '2', pairColor(1), [30, 40]]]);
    assert.deepEqual(m[0].point, {vertex: 1});
    assert.ok(m.every((x) => !x.selected && !x.flagged && !x.pending));
  });

  test('the selected pair, the flagged one (a residual far above the others) and the pair being placed', () => {
    const e = editorWith([constraint('c1', 1, 1), constraint('c2', 2, 2), constraint('c3', 3, 3), constraint('c4', 4, 4)]);
    e.selectConstraint('c2');
    e.mappingInfo.set('s1', {mode: 'affine', residuals: {c1: 1, c2: 1.2, c3: 0.9, c4: 60}});
    let m = buildMarkers(e);
    assert.deepEqual(m.filter((x) => x.selected).map((x) => x.key), ['c2']);
    assert.deepEqual(m.filter((x) => x.flagged).map((x) => x.key), ['c4']);
    e.setPending({mesh: {vertex: 9}});
    m = buildMarkers(e);
    const p = m[m.length - 1];
    assert.deepEqual([p.key, p.label, p.color, p.pending, p.selected], [PENDING_KEY, '5', pairColor(4), true, true]);
    assert.deepEqual(p.point, {vertex: 9});
    assert.equal(p.image, undefined, 'no photo end yet');
  });

  test('hidden markers hide the pairs but not the pair being placed; no sticker, no markers', () => {
    const e = editorWith([constraint('c1', 1, 1)]);
    e.setView({showMarkers: false});
    assert.deepEqual(buildMarkers(e), []);
    e.setPending({image: [5, 5]});
    assert.deepEqual(buildMarkers(e).map((x) => x.key), [PENDING_KEY]);
    assert.deepEqual(buildMarkers(new Editor()), []);
  });
});

describe('nearestMarker', () => {
  test('the nearest within the hit radius, else null', () => {
    const c = [{key: 'a', x: 0, y: 0}, {key: 'b', x: 10, y: 0}];
    assert.equal(nearestMarker(c, 2, 0), 'a');
    assert.equal(nearestMarker(c, 7, 0), 'b');
    assert.equal(nearestMarker(c, 0, MARKER_HIT_PX - 0.01), 'a');
    assert.equal(nearestMarker(c, 0, MARKER_HIT_PX), null, 'the radius is exclusive');
    assert.equal(nearestMarker([], 0, 0), null);
  });
});

describe('drawMarker', () => {
  test('draws a disc with its label on a 2D context; dashed while pending, an extra ring when flagged', () => {
    const calls = [];
    const ctx = new Proxy({}, {
      get: (target, name) => (name in target ? target[name] : (...args) => calls.push([name, ...args])),
      set: (target, name, value) => ((target[name] = value), true),
    });
    drawMarker(ctx, 10, 20, {label: '3', color: '#f00'});
    assert.deepEqual(calls.filter(([n]) => n === 'arc').length, 1);
    assert.deepEqual(calls.find(([n]) => n === 'fillText'), ['fillText', '3', 10, 20.5]);
    calls.length = 0;
    drawMarker(ctx, 0, 0, {label: '1', color: '#f00', pending: true, flagged: true, selected: true});
    assert.equal(calls.filter(([n]) => n === 'arc').length, 2);
    assert.deepEqual(calls.find(([n]) => n === 'setLineDash'), ['setLineDash', [3, 2]]);
  });
});

describe('bindMarkers', () => {
  test('both views follow the state, the selection, the drags and the frames; the photo view only on the photo tab', () => {
    const e = editorWith([constraint('c1', 1, 1)]);
    const model = {markers: null, setMarkers(m) { this.markers = m; }};
    const image = {markers: null, setMarkers(m) { this.markers = m; }};
    bindMarkers(e, model, image);
    e.applyState(2, {stickers: [sticker('s1', [constraint('c1', 1, 1), constraint('c2', 2, 2)])], next_id: 9});
    assert.deepEqual(model.markers.map((m) => m.key), ['c1', 'c2']);
    assert.deepEqual(image.markers, model.markers);
    e.selectConstraint('c2');
    assert.equal(model.markers[1].selected, true);
    e.setOverride('s1/c1', {image: [9, 9]});
    assert.deepEqual(image.markers[0].image, [9, 9]);
    e.setView({imageTab: 'atlas'});
    assert.deepEqual(image.markers, [], 'the atlas has no constraint points');
    assert.equal(model.markers.length, 2);
    e.setView({imageTab: 'photo', showMarkers: false});
    assert.deepEqual(model.markers, []);
    e.setView({showMarkers: true});
    e.mappingInfo.set('s1', {residuals: {}});
    e.showFrame({revision: 2, preview: false, format: 1, width: 1, height: 1, info: {seconds: 0, mappings: [{sticker: 's1', residuals: {c1: 1, c2: 1}}]}}, {}, 0);
    assert.equal(model.markers.length, 2);
    e.beginSession('other');
    assert.deepEqual(model.markers, [], 'a new session clears them');
  });
});

describe('module graph', () => {
  // The static imports of a module, transitively: {file or bare specifier}.
  function imports(file, seen = new Set()) {
    if (seen.has(file)) return seen;
    seen.add(file);
    if (!file.startsWith('/')) return seen;  // a package: not followed
    const text = readFileSync(file, 'utf8');
    for (const [, spec] of text.matchAll(/^\s*(?:import|export)\s[^'"]*?from\s+['"]([^'"]+)['"]/gm))
      imports(spec.startsWith('.') ? resolve(dirname(file), spec) : spec, seen);
    return seen;
  }

  test('the 2D image view and the markers pull in no three.js', () => {
    for (const f of ['image_view.js', 'markers.js']) {
      const all = [...imports(join(src, f))];
      assert.ok(all.some((x) => x.endsWith('markers.js')), `${f} reaches markers.js (the reader works)`);
      assert.deepEqual(all.filter((x) => /^three/.test(x) || x.endsWith('model_view.js')), [], `${f} imports three.js`);
    }
    assert.ok([...imports(join(src, 'model_view.js'))].includes('three'), 'the reader sees the model view\'s three.js');
  });

  test('the state, the edits, the mapping and the protocol need no DOM and no three.js', () => {
    for (const f of ['editor.js', 'signal.js', 'edit_sync.js', 'mapping.js', 'markers.js', 'protocol.js']) {
      const all = [...imports(join(src, f))];
      assert.deepEqual(all.filter((x) => !x.startsWith('/')), [], `${f} imports a package`);
      for (const file of all) assert.doesNotMatch(readFileSync(file, 'utf8').replace(/^\s*\/\/.*$/gm, ''), /\b(document|window|HTML\w*Element)\b/, `${file} touches the DOM`);
    }
  });
});
