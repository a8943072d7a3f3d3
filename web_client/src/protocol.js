// The client side of the WebSocket protocol flexistickers.v1 (protocol/README.md): edit checks,
// the binary frame header, revision gates that keep stale frames and states off the screen, and
// a SessionConnection that matches replies to requests by seq, keeps edits made while offline
// and reconnects. No DOM and no three.js here: the module runs in node too (tests/web_client).

export const SUBPROTOCOL = 'flexistickers.v1';

export const OPCODE_ATLAS = 1;
export const OPCODE_MESH = 2;
export const FORMAT_PNG = 1;
export const FORMAT_JPEG = 2;
export const FORMAT_GLB_DRACO = 3;
export const FRAME_HEADER_BYTES = 16;
/// WebSocket close code of a deleted session (DELETE /v1/sessions/{id}, --session-ttl): no reconnect.
export const CLOSE_SESSION_DELETED = 4404;
/// WebSocket close code of a session owned by another node of a scale-out deployment (it moved,
/// or its lease is still with a node that went away): reconnect soon, the balancer routes to the
/// owner (protocol/README.md "Several nodes").
export const CLOSE_SESSION_MOVED = 4503;
/// The longest wait before reconnecting after CLOSE_SESSION_MOVED: another node takes the session
/// over within seconds, so the usual backoff (up to 4 s) would only add to the failover time.
export const MOVED_RETRY_MAX_MS = 1000;

export const MODES = ['affine', 'similarity', 'perspective', 'auto', 'global-affine', 'global-perspective'];
/// A sticker's mode when it names none (the server's kDefaultMappingMode).
export const DEFAULT_MODE = 'auto';
export const MAX_NAME_BYTES = 200;
export const MAX_DRAG_BYTES = 64;
export const MAX_REQUEST_BYTES = 64;

// ---------------------------------------------------------------------------------------------
// Binary frames

/// Reads the 16-byte header of a binary message (an ArrayBuffer, or a typed array over one).
/// Returns {opcode, format, preview, revision (Number), width, height, payload (Uint8Array)} or
/// throws Error on a message too short to hold a header or with unknown opcode/format.
export function parseFrame(data) {
  const bytes = data instanceof ArrayBuffer ? new Uint8Array(data) : new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  if (bytes.byteLength < FRAME_HEADER_BYTES)
    throw new Error(`binary message of ${bytes.byteLength} bytes is shorter than the ${FRAME_HEADER_BYTES}-byte frame header`);
  const v = new DataView(bytes.buffer, bytes.byteOffset, FRAME_HEADER_BYTES);
  const opcode = v.getUint8(0), format = v.getUint8(1), flags = v.getUint8(2);
  if (opcode !== OPCODE_ATLAS && opcode !== OPCODE_MESH) throw new Error(`unknown frame opcode ${opcode}`);
  const known = opcode === OPCODE_MESH ? [FORMAT_GLB_DRACO] : [FORMAT_PNG, FORMAT_JPEG];
  if (!known.includes(format)) throw new Error(`unknown format ${format} for opcode ${opcode}`);
  const revision = v.getBigUint64(4, true);
  if (revision > BigInt(Number.MAX_SAFE_INTEGER)) throw new Error(`revision ${revision} is beyond 2^53`);
  return {
    opcode,
    format,
    preview: (flags & 1) !== 0,
    revision: Number(revision),
    width: v.getUint16(12, true),
    height: v.getUint16(14, true),
    payload: bytes.subarray(FRAME_HEADER_BYTES),
  };
}

/// Builds a frame header (what the server writes; for tests and tools).
export function makeFrameHeader({opcode, format, preview = false, revision, width = 0, height = 0}) {
  const header = new Uint8Array(FRAME_HEADER_BYTES);
  const v = new DataView(header.buffer);
  v.setUint8(0, opcode);
  v.setUint8(1, format);
  v.setUint8(2, preview ? 1 : 0);
  v.setBigUint64(4, BigInt(revision), true);
  v.setUint16(12, width, true);
  v.setUint16(14, height, true);
  return header;
}

export function mimeOfFormat(format) {
  return format === FORMAT_PNG ? 'image/png' : format === FORMAT_JPEG ? 'image/jpeg' : 'model/gltf-binary';
}

// ---------------------------------------------------------------------------------------------
// Revision gates

/// Decides whether an atlas frame may replace the one on screen: a newer revision always may; at
/// the same revision a full frame may replace a preview, never the other way round; an older
/// revision never. `offer` only asks; `accept` records what is now on screen (call it after the
/// frame is decoded, asking again first: decoding is asynchronous and a newer one may have won).
export class FrameGate {
  constructor() {
    this.reset();
  }
  reset() {
    this.revision = -1;
    this.preview = true;
  }
  offer(revision, preview) {
    if (revision > this.revision) return true;
    if (revision < this.revision) return false;
    return this.preview && !preview;
  }
  accept(revision, preview) {
    if (!this.offer(revision, preview)) return false;
    this.revision = revision;
    this.preview = preview;
    return true;
  }
}

/// Keeps the newest of a stream of revisioned values (states, mappings): `offer(revision)` is
/// true, and records it, when the revision is not older than the last one taken.
export class RevisionGate {
  constructor() {
    this.revision = -1;
  }
  offer(revision) {
    if (revision < this.revision) return false;
    this.revision = revision;
    return true;
  }
  reset() {
    this.revision = -1;
  }
}

// ---------------------------------------------------------------------------------------------
// Edits: builders and the checks the schema makes (edit.schema.json). What needs the session
// (ids that exist, points inside the mesh, index against the sticker count) only the server
// knows; those edits pass here and come back as an `error`.

const isObject = (x) => x !== null && typeof x === 'object' && !Array.isArray(x);
const isInteger = (x) => typeof x === 'number' && Number.isInteger(x);
const isFiniteNumber = (x) => typeof x === 'number' && Number.isFinite(x);
const ASSET = /^[0-9a-f]{64}$/;
const utf8Bytes = (s) => new TextEncoder().encode(s).byteLength;

const STICKER_OPTIONS = ['name', 'mask', 'mode', 'dbuffer', 'local_cull', 'cull_cos'];
const FIELDS = {
  add_sticker: {required: ['image'], optional: STICKER_OPTIONS},
  update_sticker: {required: ['sticker'], optional: STICKER_OPTIONS},
  remove_sticker: {required: ['sticker'], optional: []},
  move_sticker: {required: ['sticker', 'index'], optional: []},
  add_constraint: {required: ['sticker', 'mesh', 'image'], optional: []},
  move_constraint: {required: ['sticker', 'constraint'], optional: ['mesh', 'image', 'drag']},
  delete_constraint: {required: ['sticker', 'constraint'], optional: []},
  undo: {required: [], optional: []},
  redo: {required: [], optional: []},
};
export const EDIT_OPS = Object.keys(FIELDS);

function checkMeshPoint(p, where) {
  if (!isObject(p)) return `${where}: expected either {"vertex"} or {"face", "bary"}`;
  const keys = Object.keys(p).sort().join(',');
  if (keys === 'vertex') {
    if (!isInteger(p.vertex) || p.vertex < 0) return `${where}.vertex: expected a non-negative integer`;
    return null;
  }
  if (keys === 'bary,face') {
    if (!isInteger(p.face) || p.face < 0) return `${where}.face: expected a non-negative integer`;
    if (!Array.isArray(p.bary) || p.bary.length !== 3 || !p.bary.every(isFiniteNumber))
      return `${where}.bary: expected an array of 3 numbers`;
    if (p.bary.some((b) => b < 0 || b > 1)) return `${where}.bary: weights must be in [0, 1]`;
    const sum = p.bary[0] + p.bary[1] + p.bary[2];
    if (Math.abs(sum - 1) > 1e-6) return `${where}.bary: must sum to 1 (within 1e-6), got ${sum}`;
    return null;
  }
  return `${where}: expected either {"vertex"} or {"face", "bary"}`;
}

function checkImagePoint(q, where) {
  if (!Array.isArray(q) || q.length !== 2 || !q.every(isFiniteNumber))
    return `${where}: expected an array [x, y] of 2 numbers`;
  return null;
}

function checkStickerOption(name, value) {
  switch (name) {
    case 'name':
      if (typeof value !== 'string') return 'name: expected a string';
      if (utf8Bytes(value) > MAX_NAME_BYTES) return `name: longer than ${MAX_NAME_BYTES} bytes`;
      return null;
    case 'mask':
      if (value !== null && (typeof value !== 'string' || !ASSET.test(value))) return 'mask: expected an asset id or null';
      return null;
    case 'mode':
      if (!MODES.includes(value)) return `mode: expected one of ${MODES.join(', ')}, got ${JSON.stringify(String(value)).slice(0, 66)}`;
      return null;
    case 'dbuffer':
    case 'local_cull':
      if (typeof value !== 'boolean') return `${name}: expected true or false`;
      return null;
    case 'cull_cos':
      if (!isFiniteNumber(value)) return 'cull_cos: expected a number in [-1, 1)';
      if (value < -1 || value >= 1) return 'cull_cos: local culling threshold (cosine) must be in [-1, 1)';
      return null;
  }
  return `unknown sticker option ${name}`;
}

/// The first problem the schema finds with an edit, as a message naming the field, or null.
export function checkEdit(edit) {
  if (!isObject(edit)) return 'an edit is a JSON object';
  if (typeof edit.op !== 'string') return 'an edit is a JSON object with a string "op"';
  const spec = FIELDS[edit.op];
  if (!spec) return `op: unknown op "${edit.op}"`;
  for (const key of Object.keys(edit)) {
    if (key === 'op' || key === 'seq' || key === 'request') continue;  // any op may carry a request id
    if (!spec.required.includes(key) && !spec.optional.includes(key))
      return `unknown field "${key}" for op "${edit.op}"`;
  }
  if (edit.seq !== undefined && !isInteger(edit.seq)) return 'seq: expected an integer';
  if (edit.request !== undefined) {
    const n = typeof edit.request === 'string' ? utf8Bytes(edit.request) : 0;
    if (n < 1 || n > MAX_REQUEST_BYTES) return `request: a request id is 1 to ${MAX_REQUEST_BYTES} bytes`;
  }
  if (edit.op === 'add_constraint' && (edit.mesh === undefined || edit.image === undefined))
    return 'a constraint needs "mesh" and "image"';
  for (const key of spec.required) if (edit[key] === undefined) return `${key}: required field missing`;
  for (const key of ['sticker', 'constraint'])
    if (edit[key] !== undefined && typeof edit[key] !== 'string') return `${key}: expected a string`;
  if (edit.op === 'add_sticker' && (typeof edit.image !== 'string' || !ASSET.test(edit.image)))
    return 'image: must name an uploaded image';
  if (edit.index !== undefined && (!isInteger(edit.index) || edit.index < 0))
    return 'index: expected a non-negative integer';
  for (const key of STICKER_OPTIONS) {
    if (edit[key] === undefined) continue;
    const problem = checkStickerOption(key, edit[key]);
    if (problem) return problem;
  }
  if (edit.drag !== undefined) {
    if (typeof edit.drag !== 'string') return 'drag: expected a string';
    const n = utf8Bytes(edit.drag);
    if (n < 1 || n > MAX_DRAG_BYTES) return `drag: a drag id is 1 to ${MAX_DRAG_BYTES} bytes`;
  }
  if (edit.op === 'move_constraint' && edit.mesh === undefined && edit.image === undefined)
    return 'move_constraint needs "mesh" or "image"';
  if (edit.mesh !== undefined) {
    const problem = checkMeshPoint(edit.mesh, 'constraint.mesh');
    if (problem) return problem;
  }
  if (edit.image !== undefined && edit.op !== 'add_sticker') {
    const problem = checkImagePoint(edit.image, 'constraint.image');
    if (problem) return problem;
  }
  return null;
}

/// A mesh point from a raycast hit: face index and barycentric weights, clamped to [0, 1] and
/// renormalised so they sum to 1 as the server requires (within 1e-6).
export function facePoint(face, bary) {
  let b = bary.map((x) => (Number.isFinite(x) ? Math.min(1, Math.max(0, x)) : 0));
  let sum = b[0] + b[1] + b[2];
  if (!(sum > 0)) b = [1 / 3, 1 / 3, 1 / 3], (sum = 1);
  b = b.map((x) => x / sum);
  b[2] = Math.max(0, 1 - b[0] - b[1]);
  const round = (x) => Math.round(x * 1e9) / 1e9;
  const b0 = round(b[0]), b1 = round(b[1]);
  return {face, bary: [b0, b1, Math.max(0, round(1 - b0 - b1))]};
}

export const edits = {
  addSticker: (image, options = {}) => ({op: 'add_sticker', image, ...options}),
  updateSticker: (sticker, options) => ({op: 'update_sticker', sticker, ...options}),
  removeSticker: (sticker) => ({op: 'remove_sticker', sticker}),
  moveSticker: (sticker, index) => ({op: 'move_sticker', sticker, index}),
  addConstraint: (sticker, mesh, image) => ({op: 'add_constraint', sticker, mesh, image}),
  // `drag`: the gesture id; the moves of one drag are one undo step.
  moveConstraint: (sticker, constraint, {mesh, image, drag} = {}) => {
    const e = {op: 'move_constraint', sticker, constraint};
    if (mesh !== undefined) e.mesh = mesh;
    if (image !== undefined) e.image = image;
    if (drag !== undefined) e.drag = drag;
    return e;
  },
  deleteConstraint: (sticker, constraint) => ({op: 'delete_constraint', sticker, constraint}),
  undo: () => ({op: 'undo'}),
  redo: () => ({op: 'redo'}),
};

// ---------------------------------------------------------------------------------------------
// Server messages

const SERVER_OPS = {
  hello: ['session', 'revision', 'state', 'mesh', 'atlas'],
  ack: ['revision'],
  state: ['revision', 'state'],
  frame: ['revision', 'preview'],
  mapping: ['revision', 'sticker', 'vertices', 'distanceSum'],
  pong: ['revision'],
  error: ['status', 'message'],
  progress: ['stage', 'fraction'],
};

/// Parses a text message from the server. Returns the object, or throws Error saying what is
/// wrong (not JSON, not an object, unknown op, a field the op needs missing).
export function parseServerMessage(text) {
  let m;
  try {
    m = JSON.parse(text);
  } catch (e) {
    throw new Error(`server message is not JSON: ${e.message}`);
  }
  if (!isObject(m) || typeof m.op !== 'string') throw new Error('server message is not an object with an "op"');
  const needs = SERVER_OPS[m.op];
  if (!needs) throw new Error(`unknown server op "${m.op}"`);
  for (const key of needs) if (m[key] === undefined) throw new Error(`server "${m.op}" message without "${key}"`);
  if (m.revision !== undefined && !isInteger(m.revision)) throw new Error(`server "${m.op}": revision is not an integer`);
  if (m.state !== undefined && (!isObject(m.state) || !Array.isArray(m.state.stickers)))
    throw new Error(`server "${m.op}": state without a stickers list`);
  return m;
}

/// The sticker with this id in a state, or undefined.
export function findSticker(state, id) {
  return state?.stickers?.find((s) => s.id === id);
}

// ---------------------------------------------------------------------------------------------
// Connection

/// One WebSocket session with reconnection. Events (on(name, fn)):
///  status {state: 'connecting'|'open'|'reconnecting'|'closed', attempt, reason}
///  progress {stage, fraction}        the session is still being built
///  hello (message)                   joined (again): adopt its state; queued edits follow it
///  state (message), mapping (message), error (message: unsolicited errors, e.g. painting failed)
///  mesh {revision, payload}          the mesh GLB (once per connection)
///  frame {revision, preview, format, width, height, payload, info}: an atlas frame with its
///                                    `frame` message (`info`); not gated here (see FrameGate)
///  protocol-error (Error)            a message the client could not read
/// request(msg) sends a message with a fresh seq and resolves with the reply (ack, mapping, pong)
/// or rejects with an Error carrying .status and .serverMessage. While disconnected, edits wait
/// in order and go out after the next hello; replies to requests that were in flight when the
/// connection dropped are not coming, so those requests are sent again: give edits a "request"
/// id (moves are idempotent anyway) and the server answers a resent one without applying it twice.
export class SessionConnection {
  constructor(url, {WebSocketImpl = globalThis.WebSocket, retryDelaysMs = [200, 500, 1000, 2000, 4000], now = () => Date.now()} = {}) {
    this.url = url;
    this.WebSocketImpl = WebSocketImpl;
    this.retryDelaysMs = retryDelaysMs;
    this.now = now;
    this.handlers = new Map();
    this.seq = 0;
    this.pending = new Map();  // seq -> {msg, resolve, reject, sentAt}
    this.outbox = [];          // seqs waiting for a connection, in order
    this.socket = null;
    this.joined = false;
    this.attempt = 0;
    this.stopped = false;
    this.pendingBinary = null;
    this.timer = null;
  }

  on(name, fn) {
    if (!this.handlers.has(name)) this.handlers.set(name, []);
    this.handlers.get(name).push(fn);
    return this;
  }
  emit(name, value) {
    for (const fn of this.handlers.get(name) ?? []) fn(value);
  }

  connect() {
    this.stopped = false;
    this.open();
  }

  close() {
    this.stopped = true;
    clearTimeout(this.timer);
    if (this.socket) this.socket.close(1000, 'client closed');
    this.socket = null;
    for (const p of this.pending.values()) {
      const e = new Error('connection closed');
      e.status = 0;
      p.reject(e);
    }
    this.pending.clear();
    this.outbox = [];
    this.emit('status', {state: 'closed', attempt: this.attempt});
  }

  open() {
    this.joined = false;
    this.pendingBinary = null;
    this.emit('status', {state: this.attempt === 0 ? 'connecting' : 'reconnecting', attempt: this.attempt});
    let ws;
    try {
      ws = new this.WebSocketImpl(this.url, SUBPROTOCOL);
    } catch (e) {
      this.scheduleReconnect(e.message);
      return;
    }
    ws.binaryType = 'arraybuffer';
    this.socket = ws;
    ws.onmessage = (ev) => this.receive(ev.data);
    ws.onclose = (ev) => {
      if (this.socket !== ws) return;
      this.socket = null;
      this.joined = false;
      // Requests in flight get no reply now: send them again after the next hello.
      const inflight = [...this.pending.keys()].filter((s) => !this.outbox.includes(s));
      this.outbox = [...inflight.sort((a, b) => a - b), ...this.outbox];
      if (this.stopped) return;
      if (ev.code === CLOSE_SESSION_DELETED) {
        // The session is gone for good: reconnecting would only be refused.
        this.stopped = true;
        for (const p of this.pending.values()) {
          const e = new Error(ev.reason || 'the session was deleted');
          e.status = 404;
          p.reject(e);
        }
        this.pending.clear();
        this.outbox = [];
        this.emit('status', {state: 'deleted', reason: ev.reason, code: ev.code, attempt: this.attempt});
        return;
      }
      this.scheduleReconnect(ev.reason || `closed (${ev.code})`, ev.code,
                             ev.code === CLOSE_SESSION_MOVED ? MOVED_RETRY_MAX_MS : Infinity);
    };
    ws.onerror = () => {};
  }

  scheduleReconnect(reason, code, maxDelayMs = Infinity) {
    const delay = Math.min(maxDelayMs, this.retryDelaysMs[Math.min(this.attempt, this.retryDelaysMs.length - 1)]);
    this.attempt += 1;
    this.emit('status', {state: 'reconnecting', attempt: this.attempt, reason, code, delayMs: delay});
    clearTimeout(this.timer);
    this.timer = setTimeout(() => {
      if (!this.stopped) this.open();
    }, delay);
  }

  get connected() {
    return this.joined;
  }

  request(msg) {
    return new Promise((resolve, reject) => {
      const seq = ++this.seq;
      const body = {...msg, seq};
      this.pending.set(seq, {msg: body, resolve, reject, sentAt: null});
      if (this.joined) this.transmit(seq);
      else this.outbox.push(seq);
    });
  }

  transmit(seq) {
    const p = this.pending.get(seq);
    if (!p || !this.socket) return;
    p.sentAt = this.now();
    this.socket.send(JSON.stringify(p.msg));
  }

  /// When the request with this seq went out (ms), for latency figures.
  sentAt(seq) {
    return this.pending.get(seq)?.sentAt ?? null;
  }

  receive(data) {
    if (typeof data !== 'string') {
      let frame;
      try {
        frame = parseFrame(data);
      } catch (e) {
        this.emit('protocol-error', e);
        return;
      }
      if (frame.opcode === OPCODE_MESH) this.emit('mesh', frame);
      else this.pendingBinary = frame;  // its `frame` message follows
      return;
    }
    let m;
    try {
      m = parseServerMessage(data);
    } catch (e) {
      this.emit('protocol-error', e);
      return;
    }
    switch (m.op) {
      case 'hello': {
        this.joined = true;
        this.attempt = 0;
        this.emit('status', {state: 'open'});
        this.emit('hello', m);
        const queued = this.outbox;
        this.outbox = [];
        for (const seq of queued) this.transmit(seq);
        return;
      }
      case 'progress':
        this.emit('progress', m);
        return;
      case 'frame': {
        const bin = this.pendingBinary;
        this.pendingBinary = null;
        if (!bin || bin.revision !== m.revision) {
          this.emit('protocol-error', new Error(`frame message of revision ${m.revision} without its binary frame`));
          return;
        }
        this.emit('frame', {...bin, info: m});
        return;
      }
      case 'state':
        this.emit('state', m);
        return;
    }
    if (m.seq !== undefined && this.pending.has(m.seq)) {
      const p = this.pending.get(m.seq);
      this.pending.delete(m.seq);
      if (m.op === 'error') {
        const e = new Error(m.message);
        e.status = m.status;
        e.serverMessage = m;
        e.request = p.msg;
        p.reject(e);
      } else {
        p.resolve(m);
      }
      if (m.op === 'mapping') this.emit('mapping', m);
      return;
    }
    if (m.op === 'error') this.emit('error', m);
    else if (m.op === 'mapping') this.emit('mapping', m);
  }
}

/// The WebSocket URL of a session for a page at `location` (http -> ws, https -> wss).
export function sessionSocketUrl(location, session, token) {
  const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
  const query = token ? `?access_token=${encodeURIComponent(token)}` : '';
  return `${scheme}//${location.host}/v1/sessions/${encodeURIComponent(session)}/ws${query}`;
}

/// The constraints of one sticker whose leave-one-out residual (the frame message's
/// mappings[].residuals: {constraintId: px or null}) is far above the others': more than 3 times
/// the median of the other residuals and more than `minPx` pixels. Likely mis-clicked pairs.
export function outlierConstraints(residuals, minPx = 8) {
  const entries = Object.entries(residuals ?? {}).filter(([, r]) => Number.isFinite(r));
  const flagged = new Set();
  if (entries.length < 4) return flagged;  // too few to tell one from the rest
  for (const [id, r] of entries) {
    const others = entries.filter(([other]) => other !== id).map(([, x]) => x).sort((a, b) => a - b);
    const mid = others.length >> 1;
    const median = others.length % 2 ? others[mid] : (others[mid - 1] + others[mid]) / 2;
    if (r > Math.max(3 * median, minPx)) flagged.add(id);
  }
  return flagged;
}

