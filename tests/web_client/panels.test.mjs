// Unit tests of the pure parts of the panels (web_client/src/constraint_panel.js placeHint,
// status_bar.js workText, sticker_panel.js stickerListSignature, uploads.js stickerName):
// what the hint says next and how many pairs the mode still needs (the server's counts when its
// hello gives them), the status line's work text, when the sticker list is rebuilt, sticker names
// cut to 200 UTF-8 bytes. Run: node --test tests/web_client/. No npm packages.
import {test, describe} from 'node:test';
import assert from 'node:assert/strict';

import {Editor} from '../../web_client/src/editor.js';
import {placeHint} from '../../web_client/src/constraint_panel.js';
import {workText} from '../../web_client/src/status_bar.js';
import {stickerListSignature} from '../../web_client/src/sticker_panel.js';
import {MODEL_EXTENSIONS, extensionOf, stickerName} from '../../web_client/src/uploads.js';

const sticker = (id, n = 0, mode = 'auto') => ({id, name: id, image: 'a'.repeat(64), mask: null, mode, dbuffer: true, local_cull: true, cull_cos: 0.1,
                                               constraints: Array.from({length: n}, (_, i) => ({id: `c${i}`, mesh: {vertex: i}, image: [i, i]}))});

describe('placeHint', () => {
  test('what to click next while a pair is being placed', () => {
    assert.match(placeHint({pending: {mesh: {vertex: 1}}, count: 5, need: 3}), /^Now click the same point on the photo/);
    assert.match(placeHint({pending: {image: [1, 1]}, count: 5, need: 3}), /^Now click the same point on the model/);
  });

  test('how many more pairs the mode needs, from the editor\'s counts (the server\'s when its hello has them)', () => {
    const e = new Editor();
    e.applyHello({op: 'hello', revision: 1, state: {stickers: [], next_id: 1}, mesh: {asset: 'm'}});
    const hint = (mode, count) => placeHint({pending: null, count, need: e.minConstraints(mode)});
    assert.match(hint('global-perspective', 4), / 2 more pair\(s\) needed/);
    assert.match(hint('affine', 1), / 2 more pair\(s\) needed/);
    assert.match(hint('affine', 3), /^Drag a numbered point/);
    e.applyHello({op: 'hello', revision: 1, state: {stickers: [], next_id: 1}, mesh: {asset: 'm'}, modes: {affine: {min_constraints: 4}}});
    assert.match(hint('affine', 3), / 1 more pair\(s\) needed/);
  });

  test('why the sticker is not painted, after the hint', () => {
    assert.equal(placeHint({pending: null, count: 3, need: 3, problem: 'degenerate'}),
                 'Drag a numbered point to adjust; click the model or photo to add a pair. Not painted: degenerate.');
  });
});

describe('workText', () => {
  test('nothing without a state; offline first; recomputing while busy; else up to date', () => {
    const e = new Editor();
    assert.equal(workText(e, true), '');
    e.applyState(1, {stickers: [sticker('s1')], next_id: 2});
    assert.equal(workText(e, false), 'offline: edits wait');
    assert.equal(workText(e, true), 'recomputing…', 'no frame of revision 1 yet');
    e.frameGate.accept(1, false);
    assert.equal(workText(e, true), 'up to date');
  });
});

describe('stickerListSignature', () => {
  test('changes with what the list shows (selection, names, modes, pair counts, unpainted), not with positions', () => {
    const e = new Editor();
    e.applyState(1, {stickers: [sticker('s1', 3), sticker('s2', 1)], next_id: 3});
    const a = stickerListSignature(e);
    const moved = structuredClone(e.state);
    moved.stickers[0].constraints[0].image = [99, 99];
    e.applyState(2, moved);
    assert.equal(stickerListSignature(e), a, 'a drag does not rebuild the list (its buttons keep their clicks)');
    e.selectSticker('s1');
    const b = stickerListSignature(e);
    assert.notEqual(b, a);
    e.unpainted.set('s1', 'too few pairs');
    assert.notEqual(stickerListSignature(e), b);
    const renamed = structuredClone(e.state);
    renamed.stickers[1].name = 'new';
    e.applyState(3, renamed);
    assert.notEqual(stickerListSignature(e), b);
  });
});

describe('uploads: names', () => {
  test('a sticker name is the file name cut to 200 UTF-8 bytes, never in the middle of a character', () => {
    assert.equal(stickerName('photo.png'), 'photo.png');
    const long = 'é'.repeat(150);  // 300 bytes
    const cut = stickerName(long);
    assert.equal(new TextEncoder().encode(cut).length, 200);
    assert.equal(cut, 'é'.repeat(100));
    const odd = 'a' + 'é'.repeat(150);  // the 200th byte is the first half of an é
    assert.equal(stickerName(odd), 'a' + 'é'.repeat(99));
  });

  test('model files by extension, case-insensitive', () => {
    assert.equal(extensionOf('Mug.OBJ'), 'obj');
    assert.equal(extensionOf('noext'), '');
    assert.equal(extensionOf('a.tar.DRC'), 'drc');
    assert.ok(MODEL_EXTENSIONS.includes(extensionOf('a.glb')));
    assert.ok(!MODEL_EXTENSIONS.includes(extensionOf('photo.png')));
  });
});
