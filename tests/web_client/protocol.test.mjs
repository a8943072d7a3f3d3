// Unit tests of the browser client's protocol module (web_client/src/protocol.js) against the
// golden examples of protocol/examples, read at run time. Run: node --test tests/web_client/
// (ctest -R web_client.protocol_unit). Only node:test and node:assert: no npm packages.
import {test, describe} from 'node:test';
import assert from 'node:assert/strict';
import {readFileSync, readdirSync} from 'node:fs';
import {dirname, join} from 'node:path';
import {fileURLToPath} from 'node:url';

import {
  SUBPROTOCOL, OPCODE_ATLAS, OPCODE_MESH, FORMAT_PNG, FORMAT_JPEG, FORMAT_GLB_DRACO, FRAME_HEADER_BYTES,
  EDIT_OPS, parseFrame, makeFrameHeader, FrameGate, RevisionGate, checkEdit, facePoint, edits,
  parseServerMessage, SessionConnection, sessionSocketUrl, CLOSE_SESSION_DELETED, CLOSE_SESSION_MOVED, MOVED_RETRY_MAX_MS, outlierConstraints, MODES, DEFAULT_MODE,
} from '../../web_client/src/protocol.js';

const examples = join(dirname(fileURLToPath(import.meta.url)), '..', '..', 'protocol', 'examples');
const readText = (...parts) => readFileSync(join(examples, ...parts), 'utf8');
const jsonFiles = (...parts) => readdirSync(join(examples, ...parts)).filter((f) => f.endsWith('.json')).sort();

// ---------------------------------------------------------------------------------------------
// checkEdit against edits/valid, edits/invalid and ws/client

describe('checkEdit and the golden edits', () => {
  const expected = JSON.parse(readText('edits', 'expected_errors.json')).cases;
  const invalidFiles = jsonFiles('edits', 'invalid');

  test('the example folders are there and every invalid example has an expected_errors entry', () => {
    assert.ok(jsonFiles('edits', 'valid').length >= 10);
    assert.ok(invalidFiles.length >= 30);
    assert.deepEqual(invalidFiles, Object.keys(expected).sort());
  });

  test('accepts every edits/valid example', () => {
    for (const f of jsonFiles('edits', 'valid'))
      assert.equal(checkEdit(JSON.parse(readText('edits', 'valid', f))), null, `edits/valid/${f}`);
  });

  test('accepts every edit-like ws/client example (seq included) and names the others as non-edits', () => {
    let editLike = 0;
    for (const f of jsonFiles('ws', 'client')) {
      const m = JSON.parse(readText('ws', 'client', f));
      if (EDIT_OPS.includes(m.op)) {
        editLike += 1;
        assert.equal(checkEdit(m), null, `ws/client/${f}`);
      } else {
        // get_mapping and ping are client messages but not edits.
        assert.ok(['get_mapping', 'ping'].includes(m.op), `ws/client/${f}: unexpected op ${m.op}`);
        assert.equal(checkEdit(m), `op: unknown op "${m.op}"`, `ws/client/${f}`);
      }
    }
    assert.ok(editLike >= 5, `only ${editLike} edit-like ws/client examples`);
  });

  test('not_json is not JSON (the client never gets that far)', () => {
    assert.equal(expected['not_json.json'].schema_rejects, null);
    assert.throws(() => JSON.parse(readText('edits', 'invalid', 'not_json.json')), SyntaxError);
  });

  // Where the client's message legitimately differs from the server's (the server's wording is
  // about the REST body, a range the session knows, or a rule the client words generically), this
  // is the client's exact message; every other schema_rejects case must contain the server's text.
  const clientWording = {
    // The server speaks of "the request body" (REST); the client checks a value, not a body.
    'not_an_object.json': 'an edit is a JSON object',
    // The server checks the range [0, stickers), which needs the session; the client only the sign.
    'move_sticker_negative_index.json': 'index: expected a non-negative integer',
    // The client checks "integer" and "non-negative" in one rule; it still names the field.
    'move_sticker_fractional_index.json': 'index: expected a non-negative integer',
    // The client reports the first unknown field generically ("undo takes no fields" on the server).
    'undo_with_field.json': 'unknown field "sticker" for op "undo"',
  };

  test('rejects every edits/invalid example that the schema rejects, with the expected message', () => {
    let checked = 0;
    for (const f of invalidFiles) {
      const c = expected[f];
      if (c.schema_rejects !== true) continue;
      checked += 1;
      const problem = checkEdit(JSON.parse(readText('edits', 'invalid', f)));
      assert.equal(typeof problem, 'string', `edits/invalid/${f} was accepted`);
      if (f in clientWording) assert.equal(problem, clientWording[f], `edits/invalid/${f}`);
      else assert.ok(problem.includes(c.error), `edits/invalid/${f}: "${problem}" does not contain "${c.error}"`);
    }
    assert.ok(checked >= 25, `only ${checked} schema_rejects cases`);
  });

  // Every schema_rejects:false case, classified: what the client catches anyway, and what only the
  // server can know (the session's ids, mesh size, sticker count, undo history, raw JSON text).
  const beyondSchema = {
    // The client counts UTF-8 bytes as the server does (200 × "é" is 400 bytes).
    'update_sticker_name_too_many_bytes.json': 'rejected',
    // The client checks the barycentric sum too.
    'add_constraint_bary_sum.json': 'rejected',
    // Needs the session: ids that exist, points inside the mesh, index against the sticker count.
    'remove_unknown_sticker.json': 'accepted',
    'move_sticker_index_out_of_range.json': 'accepted',
    'add_constraint_vertex_outside_mesh.json': 'accepted',
    'add_constraint_face_outside_mesh.json': 'accepted',
    'add_constraint_unknown_sticker.json': 'accepted',
    'move_constraint_unknown_constraint.json': 'accepted',
    'redo_nothing_to_redo.json': 'accepted',
    // JSON.parse reads `1.0` as the number 1: only the server sees the JSON text.
    'move_sticker_index_one_point_zero.json': 'accepted',
  };

  test('schema_rejects:false cases: what the client catches and what it leaves to the server', () => {
    const listed = Object.keys(expected).filter((f) => expected[f].schema_rejects === false).sort();
    assert.deepEqual(listed, Object.keys(beyondSchema).sort(), 'classify every schema_rejects:false case here');
    for (const [f, verdict] of Object.entries(beyondSchema)) {
      const problem = checkEdit(JSON.parse(readText('edits', 'invalid', f)));
      if (verdict === 'accepted') assert.equal(problem, null, `edits/invalid/${f} must pass the client (the server rejects it)`);
      else assert.ok(problem?.includes(expected[f].error), `edits/invalid/${f}: "${problem}" does not contain "${expected[f].error}"`);
    }
  });

  test('names are limited in UTF-8 bytes, not characters', () => {
    assert.equal(checkEdit(edits.updateSticker('s1', {name: 'é'.repeat(100)})), null);  // 200 bytes
    assert.equal(checkEdit(edits.updateSticker('s1', {name: 'é'.repeat(101)})), 'name: longer than 200 bytes');
    assert.equal(checkEdit(edits.updateSticker('s1', {name: 'n'.repeat(200)})), null);
  });

  test('seq must be an integer when present', () => {
    assert.equal(checkEdit({op: 'undo', seq: 3}), null);
    assert.equal(checkEdit({op: 'undo', seq: 1.5}), 'seq: expected an integer');
    assert.equal(checkEdit({op: 'undo', seq: '3'}), 'seq: expected an integer');
  });

  test('the edit builders make edits checkEdit accepts', () => {
    const image = '3f8a1c0b9e2d4f6a7b8c9d0e1f2a3b4c5d6e7f8091a2b3c4d5e6f708192a3b4c';
    const built = [
      edits.addSticker(image, {name: 'x', mode: 'similarity'}),
      edits.updateSticker('s1', {cull_cos: 0.5}),
      edits.removeSticker('s1'),
      edits.moveSticker('s1', 0),
      edits.addConstraint('s1', {vertex: 3}, [1, 2]),
      edits.moveConstraint('s1', 'c2', {image: [4, 5]}),
      edits.moveConstraint('s1', 'c2', {mesh: {vertex: 1}}),
      edits.deleteConstraint('s1', 'c2'),
      edits.undo(),
      edits.redo(),
    ];
    for (const e of built) assert.equal(checkEdit(e), null, JSON.stringify(e));
    assert.deepEqual(edits.moveConstraint('s1', 'c2', {image: [4, 5]}), {op: 'move_constraint', sticker: 's1', constraint: 'c2', image: [4, 5]});
    assert.equal(checkEdit(edits.moveConstraint('s1', 'c2')), 'move_constraint needs "mesh" or "image"');
  });
});

// ---------------------------------------------------------------------------------------------
// Server messages

describe('parseServerMessage', () => {
  test('accepts every ws/server example', () => {
    const files = jsonFiles('ws', 'server');
    assert.ok(files.length >= 10);
    for (const f of files) {
      const text = readText('ws', 'server', f);
      assert.deepEqual(parseServerMessage(text), JSON.parse(text), `ws/server/${f}`);
    }
  });

  test('rejects what it cannot read', () => {
    assert.throws(() => parseServerMessage('{"op": "ack", "revision": '), /not JSON/);
    assert.throws(() => parseServerMessage('[{"op": "ack", "revision": 1}]'), /not an object with an "op"/);
    assert.throws(() => parseServerMessage('"ack"'), /not an object with an "op"/);
    assert.throws(() => parseServerMessage('{"revision": 1}'), /not an object with an "op"/);
    assert.throws(() => parseServerMessage('{"op": 3, "revision": 1}'), /not an object with an "op"/);
    assert.throws(() => parseServerMessage('{"op": "teleport", "revision": 1}'), /unknown server op "teleport"/);
    const hello = JSON.parse(readText('ws', 'server', 'hello.json'));
    delete hello.state;
    assert.throws(() => parseServerMessage(JSON.stringify(hello)), /"hello" message without "state"/);
    assert.throws(() => parseServerMessage('{"op": "pong", "revision": 4.5, "seq": 7}'), /revision is not an integer/);
    assert.throws(() => parseServerMessage('{"op": "ack", "revision": "5", "seq": 3}'), /revision is not an integer/);
    assert.throws(() => parseServerMessage('{"op": "state", "revision": 4, "state": {}}'), /state without a stickers list/);
  });
});

// ---------------------------------------------------------------------------------------------
// Binary frames

function frameMessage(header, payload) {
  const buf = new Uint8Array(header.byteLength + payload.byteLength);
  buf.set(header, 0);
  buf.set(payload, header.byteLength);
  return buf.buffer;
}

describe('parseFrame and makeFrameHeader', () => {
  test('round trip of atlas PNG, atlas JPEG preview and mesh frames', () => {
    const payload = new Uint8Array([9, 8, 7, 6, 5]);
    const cases = [
      {opcode: OPCODE_ATLAS, format: FORMAT_PNG, preview: false, revision: 7, width: 1024, height: 512},
      {opcode: OPCODE_ATLAS, format: FORMAT_JPEG, preview: true, revision: 8, width: 512, height: 256},
      {opcode: OPCODE_MESH, format: FORMAT_GLB_DRACO, preview: false, revision: 0, width: 0, height: 0},
    ];
    for (const c of cases) {
      const header = makeFrameHeader(c);
      assert.equal(header.byteLength, FRAME_HEADER_BYTES);
      const f = parseFrame(frameMessage(header, payload));
      assert.deepEqual({opcode: f.opcode, format: f.format, preview: f.preview, revision: f.revision, width: f.width, height: f.height}, c);
      assert.deepEqual([...f.payload], [...payload]);
    }
  });

  test('header bytes are the documented little-endian layout', () => {
    const h = makeFrameHeader({opcode: OPCODE_ATLAS, format: FORMAT_JPEG, preview: true, revision: 0x0102030405, width: 0x0a0b, height: 0x0c0d});
    assert.deepEqual([...h], [1, 2, 1, 0, 0x05, 0x04, 0x03, 0x02, 0x01, 0, 0, 0, 0x0b, 0x0a, 0x0d, 0x0c]);
  });

  test('reads the uint64 little-endian revision as a Number, beyond 2^32 too', () => {
    const revision = 2 ** 40 + 12345;
    const bytes = new Uint8Array(FRAME_HEADER_BYTES + 1);
    const v = new DataView(bytes.buffer);
    v.setUint8(0, OPCODE_ATLAS);
    v.setUint8(1, FORMAT_PNG);
    v.setUint32(4, revision % 2 ** 32, true);  // low word first
    v.setUint32(8, Math.floor(revision / 2 ** 32), true);
    const f = parseFrame(bytes.buffer);
    assert.equal(typeof f.revision, 'number');
    assert.equal(f.revision, revision);
    assert.equal(parseFrame(frameMessage(makeFrameHeader({opcode: OPCODE_MESH, format: FORMAT_GLB_DRACO, revision: 2 ** 33 + 1}), new Uint8Array(0))).revision, 2 ** 33 + 1);
  });

  test('accepts a typed array over part of a buffer', () => {
    const whole = new Uint8Array(4 + FRAME_HEADER_BYTES + 3);
    whole.set(makeFrameHeader({opcode: OPCODE_ATLAS, format: FORMAT_PNG, revision: 5, width: 2, height: 3}), 4);
    whole.set([1, 2, 3], 4 + FRAME_HEADER_BYTES);
    const f = parseFrame(whole.subarray(4));
    assert.equal(f.revision, 5);
    assert.equal(f.width, 2);
    assert.deepEqual([...f.payload], [1, 2, 3]);
  });

  test('throws on a too-short message and on unknown opcode or format', () => {
    assert.throws(() => parseFrame(new ArrayBuffer(FRAME_HEADER_BYTES - 1)), /shorter than the 16-byte frame header/);
    assert.throws(() => parseFrame(new ArrayBuffer(0)), /shorter/);
    assert.throws(() => parseFrame(makeFrameHeader({opcode: 3, format: FORMAT_PNG, revision: 1}).buffer), /unknown frame opcode 3/);
    assert.throws(() => parseFrame(makeFrameHeader({opcode: 0, format: FORMAT_PNG, revision: 1}).buffer), /unknown frame opcode 0/);
    assert.throws(() => parseFrame(makeFrameHeader({opcode: OPCODE_ATLAS, format: FORMAT_GLB_DRACO, revision: 1}).buffer), /unknown format 3 for opcode 1/);
    assert.throws(() => parseFrame(makeFrameHeader({opcode: OPCODE_MESH, format: FORMAT_PNG, revision: 1}).buffer), /unknown format 1 for opcode 2/);
    assert.throws(() => parseFrame(makeFrameHeader({opcode: OPCODE_ATLAS, format: 9, revision: 1}).buffer), /unknown format 9/);
    assert.throws(() => parseFrame(makeFrameHeader({opcode: OPCODE_ATLAS, format: FORMAT_PNG, revision: 2n ** 53n}).buffer), /beyond 2\^53/);
  });
});

// ---------------------------------------------------------------------------------------------
// Revision gates

describe('FrameGate', () => {
  test('a newer revision wins, an older one loses', () => {
    const g = new FrameGate();
    assert.equal(g.accept(3, false), true);
    assert.equal(g.offer(4, true), true);
    assert.equal(g.offer(4, false), true);
    assert.equal(g.offer(2, false), false);
    assert.equal(g.accept(2, false), false);
    assert.equal(g.revision, 3);
    assert.equal(g.accept(5, true), true);
    assert.equal(g.revision, 5);
    assert.equal(g.preview, true);
    assert.equal(g.offer(4, false), false);
  });

  test('at the same revision a full frame replaces a preview, never the other way round', () => {
    const g = new FrameGate();
    assert.equal(g.accept(6, true), true);
    assert.equal(g.offer(6, true), false);  // the same preview again: nothing to gain
    assert.equal(g.accept(6, false), true);
    assert.equal(g.preview, false);
    assert.equal(g.offer(6, true), false);
    assert.equal(g.accept(6, true), false);
    assert.equal(g.offer(6, false), false);
    assert.equal(g.preview, false);
  });

  test('offer only asks; reset() forgets what is on screen', () => {
    const g = new FrameGate();
    assert.equal(g.offer(0, true), true);  // anything is better than nothing
    assert.equal(g.offer(9, false), true);
    assert.equal(g.revision, -1);
    g.accept(9, false);
    assert.equal(g.offer(1, false), false);
    g.reset();
    assert.equal(g.revision, -1);
    assert.equal(g.offer(1, true), true);
    assert.equal(g.accept(0, true), true);
  });
});

describe('RevisionGate', () => {
  test('takes the same or newer revision, drops an older one, and reset() forgets', () => {
    const g = new RevisionGate();
    assert.equal(g.offer(0), true);
    assert.equal(g.offer(4), true);
    assert.equal(g.offer(4), true);
    assert.equal(g.offer(3), false);
    assert.equal(g.revision, 4);
    assert.equal(g.offer(5), true);
    assert.equal(g.offer(4), false);
    g.reset();
    assert.equal(g.revision, -1);
    assert.equal(g.offer(1), true);
  });
});

// ---------------------------------------------------------------------------------------------
// facePoint

describe('facePoint', () => {
  const sumsToOne = (p) => Math.abs(p.bary[0] + p.bary[1] + p.bary[2] - 1) <= 1e-9;
  const inUnit = (p) => p.bary.every((b) => b >= 0 && b <= 1);

  test('weights sum to 1 within 1e-9 and pass checkEdit in an add_constraint', () => {
    const inputs = [
      [0.2, 0.3, 0.5], [1 / 3, 1 / 3, 1 / 3], [0.1, 0.2, 0.3], [0.7000000001, 0.2, 0.1], [1, 0, 0], [0, 0, 1],
      [0.123456789123, 0.456789123456, 0.419754087421], [1e-12, 1 - 2e-12, 1e-12], [2, 2, 2],
    ];
    for (const bary of inputs) {
      const p = facePoint(17, bary);
      assert.equal(p.face, 17);
      assert.equal(p.bary.length, 3);
      assert.ok(sumsToOne(p), `${bary} -> ${p.bary}`);
      assert.ok(inUnit(p), `${bary} -> ${p.bary}`);
      assert.equal(checkEdit(edits.addConstraint('s1', p, [10, 20])), null, `${bary} -> ${p.bary}`);
    }
    const p = facePoint(3, [0.2, 0.3, 0.5]);
    assert.ok(Math.abs(p.bary[0] - 0.2) < 1e-9 && Math.abs(p.bary[1] - 0.3) < 1e-9 && Math.abs(p.bary[2] - 0.5) < 1e-9);
  });

  test('clamps negative weights (raycasts just outside an edge)', () => {
    const p = facePoint(5, [-0.2, 0.6, 0.6]);
    assert.ok(sumsToOne(p) && inUnit(p));
    assert.equal(p.bary[0], 0);
    assert.ok(Math.abs(p.bary[1] - 0.5) < 1e-9 && Math.abs(p.bary[2] - 0.5) < 1e-9);
    const q = facePoint(5, [1.0000001, -0.0000001, 0]);
    assert.ok(sumsToOne(q) && inUnit(q));
    assert.equal(checkEdit(edits.addConstraint('s1', q, [0, 0])), null);
  });

  test('all-zero and NaN input give the centre of the face', () => {
    for (const bary of [[0, 0, 0], [NaN, NaN, NaN], [NaN, -1, -Infinity], [-1, -2, -3]]) {
      const p = facePoint(0, bary);
      assert.ok(sumsToOne(p) && inUnit(p), `${bary} -> ${p.bary}`);
      for (const b of p.bary) assert.ok(Math.abs(b - 1 / 3) < 1e-8, `${bary} -> ${p.bary}`);
      assert.equal(checkEdit(edits.addConstraint('s1', p, [0, 0])), null);
    }
    const q = facePoint(0, [NaN, 1, 1]);
    assert.ok(sumsToOne(q));
    assert.equal(q.bary[0], 0);
  });
});

// ---------------------------------------------------------------------------------------------
// SessionConnection over a fake WebSocket

class FakeWebSocket {
  static instances = [];
  constructor(url, protocol) {
    this.url = url;
    this.protocol = protocol;
    this.sent = [];
    this.closed = null;
    this.onmessage = null;
    this.onclose = null;
    this.onerror = null;
    FakeWebSocket.instances.push(this);
  }
  send(text) {
    assert.equal(typeof text, 'string');
    this.sent.push(text);
  }
  close(code, reason) {
    this.closed = {code, reason};
  }
  // What the server does:
  deliver(data) {
    this.onmessage({data: typeof data === 'string' || data instanceof ArrayBuffer ? data : JSON.stringify(data)});
  }
  drop(code = 1006, reason = '') {
    this.onclose({code, reason});
  }
  sentMessages() {
    return this.sent.map((s) => JSON.parse(s));
  }
}

const HELLO = JSON.parse(readText('ws', 'server', 'hello.json'));
const URL_ = 'ws://127.0.0.1:8080/v1/sessions/5d0f3c2a9b8e47d1a6c3e2f1b0a99876/ws';
const tick = () => new Promise((r) => setImmediate(r));

async function waitFor(predicate, what, ms = 2000) {
  const start = Date.now();
  while (!predicate()) {
    if (Date.now() - start > ms) throw new Error(`timed out waiting for ${what}`);
    await new Promise((r) => setTimeout(r, 2));
  }
}

function connection(options = {}) {
  FakeWebSocket.instances = [];
  const events = [];
  const c = new SessionConnection(URL_, {WebSocketImpl: FakeWebSocket, retryDelaysMs: [1], ...options});
  for (const name of ['status', 'progress', 'hello', 'state', 'mapping', 'error', 'mesh', 'frame', 'protocol-error'])
    c.on(name, (value) => events.push({name, value}));
  c.connect();
  return {c, events, ws: () => FakeWebSocket.instances.at(-1), of: (name) => events.filter((e) => e.name === name).map((e) => e.value)};
}

describe('SessionConnection', () => {
  test('opens the URL with the flexistickers.v1 subprotocol and binary as ArrayBuffer', () => {
    const {c, ws, of} = connection();
    assert.equal(FakeWebSocket.instances.length, 1);
    assert.equal(ws().url, URL_);
    assert.equal(ws().protocol, SUBPROTOCOL);
    assert.equal(ws().binaryType, 'arraybuffer');
    assert.equal(c.connected, false);
    ws().deliver(HELLO);
    assert.equal(c.connected, true);
    assert.deepEqual(of('hello'), [HELLO]);
    assert.deepEqual(of('status').map((s) => s.state), ['connecting', 'open']);
    c.close();
  });

  test('requests made before hello wait and go out in order after it', async () => {
    const {c, ws} = connection();
    const a = c.request(edits.addSticker('3f8a1c0b9e2d4f6a7b8c9d0e1f2a3b4c5d6e7f8091a2b3c4d5e6f708192a3b4c'));
    const b = c.request({op: 'ping'});
    const d = c.request(edits.undo());
    await tick();
    assert.deepEqual(ws().sent, [], 'nothing may be sent before hello');
    ws().deliver({op: 'progress', stage: 'atlas', fraction: 0.5});
    assert.deepEqual(ws().sent, []);
    ws().deliver(HELLO);
    const sent = ws().sentMessages();
    assert.deepEqual(sent.map((m) => m.op), ['add_sticker', 'ping', 'undo']);
    assert.deepEqual(sent.map((m) => m.seq), [1, 2, 3]);
    // After hello requests go out at once.
    const e = c.request(edits.redo());
    assert.deepEqual(ws().sentMessages().at(-1), {op: 'redo', seq: 4});
    for (const [seq, p] of [[1, a], [2, b], [3, d], [4, e]]) {
      ws().deliver({op: seq === 2 ? 'pong' : 'ack', revision: 10 + seq, seq});
      assert.equal((await p).revision, 10 + seq);
    }
    c.close();
  });

  test('replies are matched by seq; an error rejects with .status', async () => {
    const {c, ws, of} = connection();
    ws().deliver(HELLO);
    const first = c.request(edits.removeSticker('s9'));
    const second = c.request({op: 'get_mapping', sticker: 's1'});
    const third = c.request(edits.undo());
    assert.equal(typeof c.sentAt(1), 'number');
    // Replies out of order still find their requests.
    const mapping = JSON.parse(readText('ws', 'server', 'mapping.json'));
    ws().deliver({...mapping, seq: 2});
    ws().deliver({op: 'error', status: 409, message: 'nothing to undo', seq: 3});
    ws().deliver({op: 'error', status: 422, message: 'sticker: no sticker "s9" in this session', seq: 1});
    assert.deepEqual(await second, {...mapping, seq: 2});
    assert.equal(of('mapping').length, 1);
    await assert.rejects(first, (e) => e.status === 422 && /no sticker "s9"/.test(e.message) && e.request.op === 'remove_sticker' && e.serverMessage.seq === 1);
    await assert.rejects(third, (e) => e.status === 409 && e.message === 'nothing to undo');
    assert.equal(c.sentAt(1), null);
    // An error without a matching seq is an event, not a rejection.
    const painting = JSON.parse(readText('ws', 'server', 'error_painting.json'));
    ws().deliver(painting);
    assert.deepEqual(of('error'), [painting]);
    c.close();
  });

  test('a binary atlas frame followed by its frame message is one frame event with info', () => {
    const {c, ws, of} = connection();
    ws().deliver(HELLO);
    const info = JSON.parse(readText('ws', 'server', 'frame_preview_unpainted.json'));
    const png = new Uint8Array([0x89, 0x50, 0x4e, 0x47]);
    ws().deliver(frameMessage(makeFrameHeader({opcode: OPCODE_ATLAS, format: FORMAT_JPEG, preview: true, revision: info.revision, width: 256, height: 128}), png));
    assert.equal(of('frame').length, 0, 'the binary alone is not a frame yet');
    ws().deliver(info);
    const frames = of('frame');
    assert.equal(frames.length, 1);
    assert.equal(frames[0].revision, info.revision);
    assert.equal(frames[0].preview, true);
    assert.equal(frames[0].format, FORMAT_JPEG);
    assert.equal(frames[0].width, 256);
    assert.equal(frames[0].height, 128);
    assert.deepEqual([...frames[0].payload], [...png]);
    assert.deepEqual(frames[0].info, info);
    assert.equal(of('protocol-error').length, 0);
    c.close();
  });

  test('a frame message without its binary frame is a protocol error', () => {
    const {c, ws, of} = connection();
    ws().deliver(HELLO);
    ws().deliver(readText('ws', 'server', 'frame.json'));
    assert.equal(of('frame').length, 0);
    assert.equal(of('protocol-error').length, 1);
    assert.ok(of('protocol-error')[0] instanceof Error);
    // A binary frame of another revision does not pair with it either, and is used up.
    ws().deliver(frameMessage(makeFrameHeader({opcode: OPCODE_ATLAS, format: FORMAT_PNG, revision: 3, width: 1, height: 1}), new Uint8Array(1)));
    ws().deliver({op: 'frame', revision: 4, preview: false});
    ws().deliver({op: 'frame', revision: 3, preview: false});
    assert.equal(of('frame').length, 0);
    assert.equal(of('protocol-error').length, 3);
    // Garbage is a protocol error too, and the connection goes on.
    ws().deliver(new ArrayBuffer(3));
    ws().deliver('not json');
    assert.equal(of('protocol-error').length, 5);
    assert.equal(c.connected, true);
    c.close();
  });

  test('a mesh binary frame is a mesh event', () => {
    const {c, ws, of} = connection();
    ws().deliver(HELLO);
    const glb = new Uint8Array([0x67, 0x6c, 0x54, 0x46, 2, 0, 0, 0]);
    ws().deliver(frameMessage(makeFrameHeader({opcode: OPCODE_MESH, format: FORMAT_GLB_DRACO, revision: HELLO.revision}), glb));
    const meshes = of('mesh');
    assert.equal(meshes.length, 1);
    assert.equal(meshes[0].revision, HELLO.revision);
    assert.equal(meshes[0].opcode, OPCODE_MESH);
    assert.deepEqual([...meshes[0].payload], [...glb]);
    assert.equal(of('frame').length, 0);
    c.close();
  });

  test('state and progress messages are events', () => {
    const {c, ws, of} = connection();
    const progress = JSON.parse(readText('ws', 'server', 'progress.json'));
    ws().deliver(progress);
    ws().deliver(HELLO);
    const state = JSON.parse(readText('ws', 'server', 'state_by_rest.json'));
    ws().deliver(state);
    assert.deepEqual(of('progress'), [progress]);
    assert.deepEqual(of('state'), [state]);
    c.close();
  });

  test('reconnects after the socket closes and sends the requests in flight again after the new hello', async () => {
    const {c, ws, of} = connection();
    const first = ws();
    first.deliver(HELLO);
    const done = c.request(edits.undo());
    const inflight1 = c.request(edits.moveConstraint('s1', 'c3', {image: [1, 2]}));
    const inflight2 = c.request(edits.addConstraint('s1', {vertex: 4}, [5, 6]));
    first.deliver({op: 'ack', revision: 5, seq: 1});
    assert.equal((await done).revision, 5);
    assert.equal(first.sent.length, 3);
    first.drop(1006, 'gone');
    assert.equal(c.connected, false);
    const reconnecting = of('status').filter((s) => s.state === 'reconnecting');
    assert.equal(reconnecting.length, 1);
    assert.equal(reconnecting[0].reason, 'gone');
    assert.equal(reconnecting[0].code, 1006);
    const later = c.request(edits.redo());  // made while offline: waits behind the ones in flight
    await waitFor(() => FakeWebSocket.instances.length === 2, 'the second socket');
    const second = ws();
    assert.notEqual(second, first);
    assert.equal(second.url, URL_);
    assert.deepEqual(second.sent, [], 'nothing before the new hello');
    second.deliver({...HELLO, revision: 5});
    assert.deepEqual(second.sentMessages(), [
      {op: 'move_constraint', sticker: 's1', constraint: 'c3', image: [1, 2], seq: 2},
      {op: 'add_constraint', sticker: 's1', mesh: {vertex: 4}, image: [5, 6], seq: 3},
      {op: 'redo', seq: 4},
    ]);
    assert.equal(first.sent.length, 3, 'the old socket gets nothing more');
    assert.equal(of('hello').length, 2);
    for (const seq of [2, 3, 4]) second.deliver({op: 'ack', revision: 4 + seq, seq});
    assert.deepEqual([(await inflight1).revision, (await inflight2).revision, (await later).revision], [6, 7, 8]);
    c.close();
  });

  test('a deleted session (close 4404) rejects what is pending and does not reconnect', async () => {
    const {c, ws, of} = connection();
    ws().deliver(HELLO);
    const inflight = c.request(edits.undo());
    ws().drop(CLOSE_SESSION_DELETED, 'the session was deleted');
    await assert.rejects(inflight, (e) => e.status === 404 && /deleted/.test(e.message));
    const last = of('status').at(-1);
    assert.equal(last.state, 'deleted');
    assert.equal(last.reason, 'the session was deleted');
    await new Promise((r) => setTimeout(r, 20));
    assert.equal(FakeWebSocket.instances.length, 1, 'no reconnect');
    assert.equal(c.connected, false);
  });

  test('a session owned by another node (close 4503) reconnects, waiting at most MOVED_RETRY_MAX_MS', async () => {
    // A backoff far above the cap: only the cap brings the reconnect within the wait below.
    const {c, ws, of} = connection({retryDelaysMs: [5000]});
    ws().deliver(HELLO);
    const inflight = c.request(edits.undo());
    ws().drop(CLOSE_SESSION_MOVED, 'owned by another node: reconnect');
    const moved = of('status').filter((s) => s.state === 'reconnecting' && s.code === CLOSE_SESSION_MOVED);
    assert.equal(moved.length, 1);
    assert.equal(moved[0].delayMs, MOVED_RETRY_MAX_MS);
    await waitFor(() => FakeWebSocket.instances.length >= 2, 'the second socket');
    ws().deliver({...HELLO, revision: 5});
    assert.deepEqual(ws().sentMessages(), [{op: 'undo', seq: 1}], 'the edit in flight is sent again');
    ws().deliver({op: 'ack', revision: 6, seq: 1});
    assert.equal((await inflight).revision, 6);
    c.close();
  });

  test('keeps retrying while the server is away', async () => {
    const {c, ws} = connection();
    ws().drop(1006, '');
    await waitFor(() => FakeWebSocket.instances.length === 2, 'the second socket');
    ws().drop(1011, '');
    await waitFor(() => FakeWebSocket.instances.length === 3, 'the third socket');
    const p = c.request({op: 'ping'});
    ws().deliver(HELLO);
    assert.deepEqual(ws().sentMessages(), [{op: 'ping', seq: 1}]);
    ws().deliver({op: 'pong', revision: 4, seq: 1});
    assert.equal((await p).op, 'pong');
    c.close();
  });

  test('close() rejects pending requests and stops reconnecting', async () => {
    const {c, ws, of} = connection();
    ws().deliver(HELLO);
    const inflight = c.request(edits.undo());
    const socket = ws();
    c.close();
    assert.deepEqual(socket.closed, {code: 1000, reason: 'client closed'});
    await assert.rejects(inflight, (e) => e.status === 0 && /connection closed/.test(e.message));
    assert.equal(of('status').at(-1).state, 'closed');
    // The socket's own close event after close() starts nothing.
    socket.drop(1000, 'client closed');
    await new Promise((r) => setTimeout(r, 20));
    assert.equal(FakeWebSocket.instances.length, 1);
  });

  test('close() while disconnected rejects the queued requests too', async () => {
    const {c} = connection();
    const a = c.request(edits.undo());
    const b = c.request(edits.redo());
    c.close();
    await assert.rejects(a, (e) => e.status === 0);
    await assert.rejects(b, (e) => e.status === 0);
  });
});

describe('sessionSocketUrl', () => {
  test('http gives ws, https gives wss, the token goes in access_token', () => {
    assert.equal(sessionSocketUrl({protocol: 'http:', host: '127.0.0.1:8080'}, '5d0f', undefined), 'ws://127.0.0.1:8080/v1/sessions/5d0f/ws');
    assert.equal(sessionSocketUrl({protocol: 'https:', host: 'stickers.example'}, '5d0f', ''), 'wss://stickers.example/v1/sessions/5d0f/ws');
    assert.equal(sessionSocketUrl({protocol: 'https:', host: 'stickers.example:8443'}, 'ab', 's3cr&t =x'),
                 'wss://stickers.example:8443/v1/sessions/ab/ws?access_token=s3cr%26t%20%3Dx');
    assert.equal(sessionSocketUrl({protocol: 'http:', host: 'h'}, 'a/b', 'tok'), 'ws://h/v1/sessions/a%2Fb/ws?access_token=tok');
  });
});

describe('outlierConstraints', () => {
  test('flags the pair whose residual is far above the others, only that one', () => {
    const flagged = outlierConstraints({c1: 1.2, c2: 0.8, c3: 72.1, c4: 1.5, c5: 0.9, c6: null});
    assert.deepEqual([...flagged], ['c3']);
  });
  test('nothing when the residuals are alike, small, or too few', () => {
    assert.equal(outlierConstraints({c1: 20, c2: 25, c3: 30, c4: 22}).size, 0);
    assert.equal(outlierConstraints({c1: 0.1, c2: 0.2, c3: 2.5, c4: 0.1}).size, 0, 'under 8 px is not a mis-click');
    assert.equal(outlierConstraints({c1: 1, c2: 1, c3: 90}).size, 0, 'three pairs cannot outvote one');
    assert.equal(outlierConstraints(undefined).size, 0);
  });
  test('the modes the server knows, auto first and the default', () => {
    assert.deepEqual(MODES, ['affine', 'similarity', 'perspective', 'auto', 'global-affine', 'global-perspective']);
    assert.equal(DEFAULT_MODE, 'auto');
  });
});

