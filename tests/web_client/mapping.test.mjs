// Unit tests of the mapping requests (web_client/src/mapping.js MappingSync) over a fake
// connection: asked for only while the heat map or the overlay shows it and the mesh is loaded,
// one request at a time and one more when the state moved on meanwhile, an older reply or another
// sticker's never shown. Run: node --test tests/web_client/. No npm packages.
import {test, describe} from 'node:test';
import assert from 'node:assert/strict';

import {Editor} from '../../web_client/src/editor.js';
import {MappingSync} from '../../web_client/src/mapping.js';

class FakeConnection {
  constructor() {
    this.sent = [];
  }
  request(msg) {
    return new Promise((resolve, reject) => this.sent.push({msg, resolve, reject}));
  }
}
const tick = () => new Promise((r) => setImmediate(r));
const sticker = (id) => ({id, name: id, image: 'a'.repeat(64), mask: null, mode: 'auto', dbuffer: true, local_cull: true, cull_cos: 0.1, constraints: []});
const reply = (revision, s = 's2') => ({op: 'mapping', revision, sticker: s, vertices: [[0, 0]], distanceSum: [0]});

function setup() {
  const e = new Editor();
  const conn = new FakeConnection();
  e.conn = conn;
  const sync = new MappingSync(e);
  const shown = [];
  e.signals.mappingChanged.add((m) => shown.push(m));
  e.applyState(1, {stickers: [sticker('s1'), sticker('s2')], next_id: 3});
  return {e, conn, sync, shown};
}

describe('MappingSync', () => {
  test('nothing is asked while neither the heat map nor the overlay is shown, or before the mesh', () => {
    const {e, conn} = setup();
    e.setMesh('m', new Int32Array(3));
    assert.equal(conn.sent.length, 0, 'texture shading, no overlay');
    e.setView({showWire: true});
    assert.deepEqual(conn.sent.map((s) => s.msg), [{op: 'get_mapping', sticker: 's2'}]);
    const other = setup();
    other.e.setView({shading: 'heat'});
    assert.equal(other.conn.sent.length, 0, 'no mesh yet');
    other.e.setMesh('m', new Int32Array(3));
    assert.equal(other.conn.sent.length, 1, 'asked once the mesh is there');
  });

  test('one request at a time; a state that came meanwhile asks again after it; an up-to-date one is not asked again', async () => {
    const {e, conn, shown} = setup();
    e.setMesh('m', new Int32Array(3));
    e.setView({shading: 'heat'});
    e.applyState(2, e.state);
    e.applyState(3, e.state);
    assert.equal(conn.sent.length, 1);
    conn.sent[0].resolve(reply(1));
    await tick();
    assert.equal(shown.length, 1);
    assert.equal(conn.sent.length, 2, 'once more for revision 3');
    conn.sent[1].resolve(reply(3));
    await tick();
    assert.equal(e.mapping.revision, 3);
    e.selectConstraint(null);  // no change of sticker: the mapping is current
    assert.equal(conn.sent.length, 2);
  });

  test('an older reply than the one shown, or one for another sticker, is dropped', async () => {
    const {e, conn, shown} = setup();
    e.setMesh('m', new Int32Array(3));
    e.setView({shading: 'heat'});
    conn.sent[0].resolve(reply(5));
    await tick();
    e.selectSticker('s1');
    assert.equal(e.mapping, null, 'another sticker: forgotten');
    assert.equal(conn.sent[1].msg.sticker, 's1');
    conn.sent[1].resolve(reply(5, 's2'));  // the old sticker's answer
    await tick();
    assert.equal(e.mapping, null);
    e.mappingGate.offer(9);
    e.applyState(9, e.state);
    conn.sent[2].resolve(reply(8, 's1'));
    await tick();
    assert.equal(e.mapping, null, 'older than the gate');
    assert.equal(shown.length, 1);
  });

  test('a sticker without a mapping (409, 404) shows none', async () => {
    const {e, conn, shown} = setup();
    e.setMesh('m', new Int32Array(3));
    e.setView({showWire: true});
    const err = new Error('too few constraints');
    err.status = 409;
    conn.sent[0].reject(err);
    await tick();
    assert.deepEqual(shown, [null]);
  });
});
