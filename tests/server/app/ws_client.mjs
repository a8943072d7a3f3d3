// A Node `ws` client of the WebSocket protocol flexistickers.v1, run by
// tests/server/app/websocket_e2e_test.cpp (WebSocketE2E.NodeWsClientJoinsAndEdits).
// Usage: node ws_client.mjs ws://127.0.0.1:PORT/v1/sessions/ID/ws
// Joins, checks the hello, the mesh frame (opcode 2, format 3, a GLB) and the first atlas frame
// (opcode 1, format 1, a PNG of the joined revision; drag previews are JPEG, format 2), moves the first constraint of the first
// sticker in the image, then waits for its ack, the state broadcast and a full-resolution atlas
// frame of the new revision. Prints one JSON summary line; exit 0 on success, 1 on a failed check
// or after 10 s, 2 for bad usage, 77 (skipped) when the ws package is not installed
// (`npm ci --prefix tests/server/app`).
import path from 'node:path';
import { createRequire } from 'node:module';

const here = path.dirname(new URL(import.meta.url).pathname);
const require = createRequire(path.join(here, 'package.json'));
let WebSocket;
try {
  WebSocket = require('ws');
} catch (e) {
  console.log('SKIP: the ws package is not installed (npm ci --prefix tests/server/app)');
  process.exit(77);
}

const url = process.argv[2];
if (!url) {
  console.error('usage: node ws_client.mjs ws://HOST:PORT/v1/sessions/ID/ws');
  process.exit(2);
}

function fail(message) {
  console.log(`FAIL: ${message}`);
  process.exit(1);
}
const timer = setTimeout(() => fail(`timed out in step "${step}"`), 10000);

// The 16-byte binary frame header (server/app/api.h Api::frameHeader), little endian.
function header(buf) {
  if (buf.length < 16) fail(`binary frame of ${buf.length} bytes has no header`);
  return {
    opcode: buf[0],
    format: buf[1],
    flags: buf[2],
    revision: Number(buf.readBigUInt64LE(4)),
    width: buf.readUInt16LE(12),
    height: buf.readUInt16LE(14),
  };
}

const ws = new WebSocket(url, 'flexistickers.v1');
ws.binaryType = 'nodebuffer';
let step = 'hello';
let joined = 0;
let target = 0;
const seen = { ack: false, state: false, frame: false };
const summary = { messages: 0 };

ws.on('open', () => {
  if (ws.protocol !== 'flexistickers.v1') fail(`subprotocol "${ws.protocol}"`);
});
ws.on('error', (e) => fail(`socket error: ${e.message}`));
ws.on('close', (code) => {
  if (step !== 'done') fail(`closed (${code}) in step "${step}"`);
});
ws.on('message', (data, isBinary) => {
  summary.messages++;
  if (isBinary) {
    const h = header(data);
    if (step === 'hello') fail('binary frame before hello');
    if (step === 'mesh') {
      if (h.opcode !== 2 || h.format !== 3) fail(`expected the mesh frame, got opcode ${h.opcode} format ${h.format}`);
      if (h.revision !== joined) fail(`mesh frame revision ${h.revision}, joined at ${joined}`);
      if (data.subarray(16, 20).toString('latin1') !== 'glTF') fail('mesh payload is not a GLB');
      summary.mesh_bytes = data.length - 16;
      step = 'atlas';
      return;
    }
    if (h.opcode !== 1) fail(`unexpected binary opcode ${h.opcode}`);
    const png = h.format === 1 && data.subarray(17, 20).toString('latin1') === 'PNG';
    const jpeg = h.format === 2 && data[16] === 0xff && data[17] === 0xd8;
    if (!png && !jpeg) fail(`atlas frame of format ${h.format} is neither PNG (1) nor JPEG (2)`);
    if ((h.flags & 1) === 0 && !png) fail('a full-resolution atlas frame is not a PNG');
    if (h.width <= 0 || h.height <= 0) fail(`atlas frame ${h.width}x${h.height}`);
    if (step === 'atlas') {
      if (h.revision !== joined) fail(`first atlas frame revision ${h.revision}, joined at ${joined}`);
      summary.atlas = `${h.width}x${h.height}`;
      step = 'edit';
      sendEdit();
      return;
    }
    if (step === 'wait' && h.revision === target && (h.flags & 1) === 0) seen.frame = true;
    if (step === 'wait' && h.revision > target) fail(`frame revision ${h.revision} beyond ${target}`);
  } else {
    const m = JSON.parse(data.toString('utf8'));
    if (step === 'hello') {
      if (m.op !== 'hello') fail(`first message is "${m.op}", not hello`);
      if (typeof m.revision !== 'number' || !m.state || !Array.isArray(m.state.stickers)) fail('hello without state');
      joined = m.revision;
      summary.joined_revision = joined;
      summary.hello = m;
      step = 'mesh';
      return;
    }
    if (m.op === 'error') fail(`error: ${JSON.stringify(m)}`);
    if (m.op === 'ack' && m.seq === 1) {
      if (m.revision !== joined + 1) fail(`ack revision ${m.revision}, expected ${joined + 1}`);
      seen.ack = true;
    }
    if (m.op === 'state' && m.revision === target) seen.state = true;
  }
  if (step === 'wait' && seen.ack && seen.state && seen.frame) {
    step = 'done';
    clearTimeout(timer);
    summary.revision = target;
    delete summary.hello;
    console.log(JSON.stringify(summary));
    ws.close(1000);
  }
});

function sendEdit() {
  const sticker = summary.hello.state.stickers[0];
  if (!sticker || sticker.constraints.length === 0) fail('the session has no constraint to move');
  const c = sticker.constraints[0];
  target = joined + 1;
  step = 'wait';
  ws.send(JSON.stringify({
    op: 'move_constraint',
    sticker: sticker.id,
    constraint: c.id,
    image: [c.image[0] + 3, c.image[1] + 2],
    seq: 1,
  }));
}
