// The sticker editor: joins a session over the WebSocket, shows the model and the selected
// sticker's photo side by side, places / drags / deletes constraint pairs, streams edits and shows
// the atlas frames the server paints (never a stale one over a newer one), manages stickers, and
// shows the mapping overlay, the F heat map and the atlas. The server owns the state: local drags
// are shown at once and reconciled with the server's state by revision.
import {
  FORMAT_PNG, FrameGate, MODES, DEFAULT_MODE, RevisionGate, outlierConstraints, SessionConnection, checkEdit, edits, facePoint, findSticker,
  mimeOfFormat, sessionSocketUrl,
} from './protocol.js';
import {ModelView} from './model_view.js';
import {ImageView} from './image_view.js';
import {pairColor} from './colors.js';

const $ = (id) => document.getElementById(id);
const PENDING = '__pending';
const MODEL_EXTENSIONS = ['obj', 'ply', 'off', 'gltf', 'glb', 'drc'];

class App {
  constructor() {
    const params = new URLSearchParams(location.search);
    this.token = params.get('token') || '';
    this.sessionId = null;
    this.conn = null;
    this.stats = {framesShown: 0, previewsShown: 0, fullShown: 0, framesDropped: 0, lastLatencyMs: null, errors: [], frameLog: []};

    this.model = new ModelView($('model-view'), {
      onPick: (hit) => this.placeMeshEnd(facePoint(hit.face, hit.bary)),
      onMarkerDown: (key) => this.startGesture(key),
      onMarkerDrag: (key, hit) => this.dragEnd(key, {mesh: facePoint(hit.face, hit.bary)}),
      onMarkerUp: () => {},
    });
    this.image = new ImageView($('image-view'), {
      onPick: (q) => this.placeImageEnd(q),
      onMarkerDown: (key) => this.startGesture(key),
      onMarkerDrag: (key, q) => this.dragEnd(key, {image: q}),
      onMarkerUp: () => {},
    });
    // Drag-gesture ids: this page's random tag and a counter, so a reload (or a collaborator)
    // never continues another page's gesture.
    this.clientTag = Math.random().toString(36).slice(2, 10);
    this.requests = 0;
    this.shading = 'texture';
    this.imageTab = 'photo';
    this.showWire = false;
    this.showMarkers = true;
    this.resetSession();
    this.installUi();
    window.flexi = this;  // for the console and the browser tests
  }

  resetSession() {
    this.state = null;
    this.hello = null;
    this.stateGate = new RevisionGate();
    this.frameGate = new FrameGate();
    this.mappingGate = new RevisionGate();
    this.latestRevision = -1;
    this.selectedSticker = null;
    this.selectedConstraint = null;
    this.pending = null;        // a pair being placed: {mesh?, image?, created?}
    this.overrides = new Map(); // "s/c" -> {mesh?, image?}: local drags not yet in the server's state
    this.drags = new Map();     // "s/c" -> {inflight, latest, ackRevision}
    this.editTimes = [];        // [{revision, sentAt}] for the frame latency
    this.photos = new Map();    // asset -> Promise<ImageBitmap>
    this.shownPhoto = null;
    this.atlasImage = null;
    this.mapping = null;
    this.mappingInflight = false;
    this.mappingAgain = false;
    this.meshAsset = null;
    this.meshFaces = null;      // server vertex ids, 3 per face
    this.unpainted = new Map(); // sticker -> problem, from the last frame
    this.mappingInfo = new Map(); // sticker -> {mode, residuals}, from the last frame
    this.pendingSelect = null;
    this.gesture = null;
    this.gestures = 0;
  }

  // -------------------------------------------------------------------------------------------
  // Session

  async start() {
    const params = new URLSearchParams(location.search);
    const session = params.get('session');
    if (session) return this.join(session);
    try {
      const res = await this.fetch('/v1/demo');
      if (res.ok) {
        const {session: demo} = await res.json();
        history.replaceState(null, '', this.pageUrl(demo));
        return this.join(demo);
      }
      if (res.status === 401) {
        const text = this.token ? 'The access token in this link is not accepted by the server.'
                                : 'This server needs an access token: open the link with ?token=… added.';
        this.banner(text);
        return this.showStart(text);
      }
    } catch (e) {
      // No server answer: say so below.
    }
    this.showStart('Upload a model to start (New model…, or drop a file here).');
  }

  showStart(text) {
    this.image.setPlaceholder(text);
    this.setStatus('closed', 'no session');
    this.refreshUi();
  }

  pageUrl(session) {
    const p = new URLSearchParams();
    p.set('session', session);
    if (this.token) p.set('token', this.token);
    return `${location.pathname}?${p}`;
  }

  join(id) {
    if (this.conn) this.conn.close();
    this.resetSession();
    this.stats.lastLatencyMs = null;
    this.stats.frameLog = [];
    this.sessionId = id;
    this.image.setImage(null);
    this.image.setPlaceholder('Connecting…');
    const conn = new SessionConnection(sessionSocketUrl(location, id, this.token));
    this.conn = conn;
    conn.on('status', (s) => this.onStatus(conn, s));
    conn.on('progress', (m) => this.showProgress(`Building the session: ${m.stage}`, m.fraction));
    conn.on('hello', (m) => this.onHello(m));
    conn.on('mesh', (f) => this.onMesh(f));
    conn.on('frame', (f) => this.onFrame(f));
    conn.on('state', (m) => this.applyState(m.revision, m.state));
    conn.on('error', (m) => this.toast(`Server: ${m.message}`));
    conn.on('protocol-error', (e) => this.toast(`Protocol: ${e.message}`));
    conn.connect();
  }

  onStatus(conn, s) {
    if (conn !== this.conn) return;
    if (s.state === 'open') {
      this.setStatus('open', 'connected');
      this.banner(null);
    } else if (s.state === 'reconnecting') {
      this.setStatus('reconnecting', 'reconnecting…');
      if (s.attempt > 0) {
        this.banner(`Connection lost${s.reason ? ` (${s.reason})` : ''}. Reconnecting (attempt ${s.attempt})… Your edits are kept and sent when the connection is back.`);
        this.probeSession(conn);
      }
    } else if (s.state === 'connecting') {
      this.setStatus('connecting', 'connecting…');
    } else if (s.state === 'deleted') {
      this.hideProgress();
      this.setStatus('closed', 'session deleted');
      this.banner(`This session was deleted${s.reason ? ` (${s.reason})` : ''}. Upload a model (New model…) or open the demo.`);
    }
  }

  // Why does the WebSocket not open? A browser cannot see the HTTP status of a refused upgrade.
  async probeSession(conn) {
    let res;
    try {
      res = await this.fetch(`/v1/sessions/${this.sessionId}`);
    } catch (e) {
      return;  // the server is down: keep retrying
    }
    if (conn !== this.conn || res.status === 200 || res.status === 202) return;
    const problem = await res.json().catch(() => ({}));
    if (res.status === 404 || res.status === 422 || res.status === 401 || res.status === 400) {
      conn.close();
      this.hideProgress();
      const what = res.status === 404 ? `Session ${this.sessionId} does not exist on this server.` : `Cannot open the session: ${problem.detail ?? res.statusText}`;
      this.banner(`${what} Upload a model (New model…) or open the demo.`);
      this.setStatus('closed', 'not connected');
      this.image.setPlaceholder(what);
    }
  }

  onHello(m) {
    if (m.revision < this.frameGate.revision) {
      // The server is behind what we showed (another store): start over from its state.
      this.frameGate.reset();
      this.stateGate.reset();
    }
    this.hello = m;
    this.hideProgress();
    this.stateGate.revision = Math.min(this.stateGate.revision, m.revision);
    this.applyState(m.revision, m.state);
    if (m.mesh.asset !== this.meshAsset) this.showProgress('Loading the model…', 0);
  }

  async onMesh(frame) {
    const asset = this.hello?.mesh?.asset ?? null;
    if (asset && asset === this.meshAsset && this.model.hasMesh) return;  // a reconnect: same mesh
    try {
      await this.model.setMesh(frame.payload);
    } catch (e) {
      this.toast(`Cannot show the model: ${e.message}`);
      return;
    }
    this.meshAsset = asset;
    const faces = this.model.mesh.geometry.index.count / 3;
    this.meshFaces = new Int32Array(3 * faces);
    for (let f = 0; f < faces; f++) {
      const corners = this.model.faceCorners(f);
      for (let k = 0; k < 3; k++) this.meshFaces[3 * f + k] = this.model.serverVertexOf(corners[k]);
    }
    this.hideProgress();
    const sticker = this.currentSticker();
    this.model.fit(sticker ? sticker.constraints.map((c) => this.model.pointPosition(c.mesh)).filter(Boolean) : null);
    if (this.atlasImage) this.model.setAtlas(this.atlasImage, {preview: this.atlasPreview});
    this.model.setShading(this.shading);
    this.refreshMarkers();
    this.refreshMapping();
  }

  async onFrame(frame) {
    if (!this.frameGate.offer(frame.revision, frame.preview)) {
      this.stats.framesDropped++;
      return;
    }
    let bitmap;
    try {
      const blob = new Blob([frame.payload], {type: mimeOfFormat(frame.format)});
      bitmap = await createImageBitmap(blob, {premultiplyAlpha: 'none', colorSpaceConversion: 'none'});
    } catch (e) {
      this.toast(`Cannot decode an atlas frame: ${e.message}`);
      return;
    }
    // Decoding took time: a newer frame may have been shown meanwhile.
    if (!this.frameGate.accept(frame.revision, frame.preview)) {
      this.stats.framesDropped++;
      return;
    }
    this.atlasImage = bitmap;
    this.atlasPreview = frame.preview;
    this.model.setAtlas(bitmap, {preview: frame.preview});
    if (this.imageTab === 'atlas') this.image.setImage(bitmap, {keepView: true});
    this.stats.framesShown++;
    if (frame.preview) this.stats.previewsShown++;
    else this.stats.fullShown++;
    this.stats.lastFrame = {revision: frame.revision, preview: frame.preview, format: frame.format === FORMAT_PNG ? 'png' : 'jpeg', width: frame.width, height: frame.height, seconds: frame.info.seconds};
    this.unpainted = new Map((frame.info.unpainted ?? []).map((u) => [u.sticker, u.problem]));
    // Per sticker: the mode that painted it and each pair's leave-one-out residual (a mis-click stands out).
    this.mappingInfo = new Map((frame.info.mappings ?? []).map((m) => [m.sticker, m]));
    this.refreshMarkers();
    const shown = this.editTimes.filter((e) => e.revision <= frame.revision);
    let latency = null;
    if (shown.length) {
      const newest = shown[shown.length - 1];
      latency = Math.round(performance.now() - newest.sentAt);
      this.stats.lastLatencyMs = latency;
      // The newest stays for the full frame of the same revision that follows a preview.
      this.editTimes = this.editTimes.filter((e) => e.revision >= newest.revision);
    }
    // Edit -> frame on screen, per frame (for the status line, tests and tuning).
    this.stats.frameLog.push({revision: frame.revision, preview: frame.preview, paintMs: Math.round(frame.info.seconds * 1000), latencyMs: latency});
    if (this.stats.frameLog.length > 100) this.stats.frameLog.shift();
    this.refreshUi();
  }

  applyState(revision, state) {
    if (!this.stateGate.offer(revision)) return;
    this.state = state;
    this.latestRevision = Math.max(this.latestRevision, revision);
    // Local drags the server has caught up with are the server's now.
    for (const [key, d] of this.drags) {
      if (!d.inflight && !d.latest && d.ackRevision <= revision) {
        this.drags.delete(key);
        this.overrides.delete(key);
      }
    }
    if (this.pendingSelect && findSticker(state, this.pendingSelect)) {
      this.selectedSticker = this.pendingSelect;
      this.pendingSelect = null;
    }
    if (!findSticker(state, this.selectedSticker)) {
      this.selectedSticker = state.stickers.length ? state.stickers[state.stickers.length - 1].id : null;
      this.selectedConstraint = null;
      this.pending = null;
      this.mapping = null;
      this.mappingGate.reset();
    }
    const sticker = findSticker(state, this.selectedSticker);
    if (this.pending?.created && sticker?.constraints.some((c) => c.id === this.pending.created)) {
      this.selectedConstraint = this.pending.created;
      this.pending = null;
    }
    if (this.selectedConstraint && !sticker?.constraints.some((c) => c.id === this.selectedConstraint))
      this.selectedConstraint = null;
    this.showSelectedPhoto();
    this.refreshUi();
    this.refreshMarkers();
    this.refreshMapping();
  }

  // -------------------------------------------------------------------------------------------
  // Edits

  send(edit) {
    // A request id on everything but moves (moves are idempotent): an edit resent after a lost
    // acknowledgement is answered, not applied twice.
    if (edit.op !== 'move_constraint') edit = {...edit, request: `${this.clientTag}.r${++this.requests}`};
    const problem = checkEdit(edit);
    if (problem) {
      this.toast(`Not sent: ${problem}`);
      return Promise.reject(new Error(problem));
    }
    if (!this.conn) return Promise.reject(new Error('no session'));
    const sentAt = performance.now();
    return this.conn.request(edit).then(
      (ack) => {
        this.latestRevision = Math.max(this.latestRevision, ack.revision);
        this.editTimes.push({revision: ack.revision, sentAt});
        if (this.editTimes.length > 200) this.editTimes.shift();
        this.refreshUi();
        return ack;
      },
      (e) => {
        this.stats.errors.push({status: e.status, message: e.message});
        throw e;
      });
  }

  sendOrToast(edit, what) {
    return this.send(edit).catch((e) => {
      if (e.status !== undefined) this.toast(`${what}: ${e.message}`);
      return null;
    });
  }

  currentSticker() {
    return findSticker(this.state, this.selectedSticker);
  }

  /// The sticker's constraints with the local drags applied.
  constraintsOf(sticker) {
    return sticker.constraints.map((c) => {
      const o = this.overrides.get(`${sticker.id}/${c.id}`);
      return o ? {...c, ...o} : c;
    });
  }

  placeMeshEnd(point) {
    if (!this.canPlace()) return;
    this.selectedConstraint = null;
    if (this.pending?.image && !this.pending.mesh) return this.addPair(point, this.pending.image);
    this.pending = {mesh: point};
    this.refreshMarkers();
    this.refreshUi();
  }

  placeImageEnd(q) {
    if (!this.canPlace()) return;
    this.selectedConstraint = null;
    if (this.pending?.mesh && !this.pending.image) return this.addPair(this.pending.mesh, q);
    this.pending = {image: q};
    this.refreshMarkers();
    this.refreshUi();
  }

  canPlace() {
    if (!this.state) return false;
    if (!this.currentSticker()) {
      this.toast('Add a photo first (Add photo…): constraints belong to a sticker.', 'info');
      return false;
    }
    return true;
  }

  addPair(mesh, image) {
    const sticker = this.selectedSticker;
    this.pending = {mesh, image, sending: true};
    this.refreshMarkers();
    this.send(edits.addConstraint(sticker, mesh, image.map((x) => Math.round(x * 100) / 100))).then(
      (ack) => {
        if (!this.pending?.sending) return;
        // The state with the new constraint may have come first.
        if (this.currentSticker()?.constraints.some((c) => c.id === ack.created)) {
          this.pending = null;
          this.selectedConstraint = ack.created;
          this.refreshMarkers();
          this.refreshUi();
        } else {
          this.pending.created = ack.created;
        }
      },
      (e) => {
        this.pending = null;
        this.refreshMarkers();
        if (e.status !== undefined) this.toast(`Constraint not added: ${e.message}`);
      });
  }

  // A press on a marker: selects the pair and starts a gesture whose moves are one undo step.
  startGesture(constraint) {
    this.selectConstraint(constraint);
    this.gesture = `${this.clientTag}.${++this.gestures}`;
  }

  dragEnd(constraint, fields) {
    const sticker = this.selectedSticker;
    if (!sticker || constraint === PENDING) return;
    fields = {...fields, drag: this.gesture ?? `${this.clientTag}.${++this.gestures}`};
    const key = `${sticker}/${constraint}`;
    this.overrides.set(key, {...this.overrides.get(key), ...fields});
    let d = this.drags.get(key);
    if (!d) this.drags.set(key, (d = {inflight: false, latest: null, ackRevision: -1}));
    d.latest = {...d.latest, ...fields};
    this.refreshMarkers();
    if (!d.inflight) this.flushDrag(sticker, constraint, key, d);
  }

  // One move per constraint in flight; moves made meanwhile are merged into the next one.
  flushDrag(sticker, constraint, key, d) {
    const fields = d.latest;
    d.latest = null;
    d.inflight = true;
    if (fields.image) fields.image = fields.image.map((x) => Math.round(x * 100) / 100);
    this.send(edits.moveConstraint(sticker, constraint, fields)).then(
      (ack) => {
        d.ackRevision = Math.max(d.ackRevision, ack.revision);
      },
      (e) => {
        if (e.status !== undefined) this.toast(`Move refused: ${e.message}`);
        d.latest = null;
        this.overrides.delete(key);
      }).finally(() => {
      d.inflight = false;
      if (d.latest) return this.flushDrag(sticker, constraint, key, d);
      if (d.ackRevision <= this.stateGate.revision) {
        this.drags.delete(key);
        this.overrides.delete(key);
        this.refreshMarkers();
        this.refreshUi();
      }
    });
  }

  /// Moves the selected pair's photo point by (dx, dy) pixels; a burst of nudges (less than a
  /// second apart) on one pair is one undo step, like a drag.
  nudge(dx, dy) {
    const sticker = this.currentSticker();
    const c = sticker && this.constraintsOf(sticker).find((x) => x.id === this.selectedConstraint);
    if (!c) return;
    const now = performance.now();
    if (!(this.lastNudge && this.lastNudge.constraint === c.id && now - this.lastNudge.at < 1000))
      this.gesture = `${this.clientTag}.${++this.gestures}`;
    this.lastNudge = {constraint: c.id, at: now};
    this.dragEnd(c.id, {image: [c.image[0] + dx, c.image[1] + dy]});
    this.refreshUi();
  }

  deleteSelected() {
    if (this.pending) return this.cancelPending();
    if (!this.selectedConstraint || !this.selectedSticker) return;
    const c = this.selectedConstraint;
    this.selectedConstraint = null;
    this.sendOrToast(edits.deleteConstraint(this.selectedSticker, c), 'Delete refused');
  }

  cancelPending() {
    this.pending = null;
    this.selectedConstraint = null;
    this.refreshMarkers();
    this.refreshUi();
  }

  undo() {
    this.send(edits.undo()).catch((e) => e.status !== undefined && this.toast(e.status === 409 ? 'Nothing to undo.' : `Undo: ${e.message}`, 'info'));
  }
  redo() {
    this.send(edits.redo()).catch((e) => e.status !== undefined && this.toast(e.status === 409 ? 'Nothing to redo.' : `Redo: ${e.message}`, 'info'));
  }

  selectSticker(id) {
    if (id === this.selectedSticker) return;
    this.selectedSticker = id;
    this.selectedConstraint = null;
    this.pending = null;
    this.mapping = null;
    this.mappingGate.reset();
    this.showSelectedPhoto();
    this.refreshUi();
    this.refreshMarkers();
    this.refreshMapping();
  }

  selectConstraint(id) {
    this.selectedConstraint = id;
    this.pending = null;
    this.refreshMarkers();
    this.refreshUi();
  }

  // -------------------------------------------------------------------------------------------
  // Photos, mapping, markers

  photo(asset) {
    if (!this.photos.has(asset)) {
      const p = this.fetch(`/v1/sessions/${this.sessionId}/images/${asset}`)
          .then((res) => {
            if (!res.ok) throw new Error(`the photo could not be loaded (HTTP ${res.status})`);
            return res.blob();
          })
          .then((blob) => createImageBitmap(blob));
      p.catch(() => this.photos.delete(asset));
      this.photos.set(asset, p);
    }
    return this.photos.get(asset);
  }

  showSelectedPhoto() {
    if (this.imageTab !== 'photo') return;
    const sticker = this.currentSticker();
    if (!sticker) {
      this.shownPhoto = null;
      this.image.setImage(null);
      this.image.setPlaceholder(this.state ? 'No sticker yet: add a photo (Add photo…, or drop one here).' : 'Connecting…');
      return;
    }
    if (this.shownPhoto === sticker.image) return;
    this.shownPhoto = sticker.image;
    this.image.setImage(null);
    this.image.setPlaceholder('Loading the photo…');
    this.photo(sticker.image).then(
      (bitmap) => {
        if (this.shownPhoto === sticker.image && this.imageTab === 'photo') this.image.setImage(bitmap);
      },
      (e) => {
        this.shownPhoto = null;
        this.image.setPlaceholder(`Cannot show the photo: ${e.message}`);
      });
  }

  needMapping() {
    return (this.showWire || this.shading === 'heat') && this.currentSticker() && this.meshFaces;
  }

  refreshMapping() {
    if (!this.needMapping() || !this.conn) return;
    if (this.mappingInflight) {
      this.mappingAgain = true;
      return;
    }
    const sticker = this.selectedSticker;
    if (this.mapping && this.mapping.sticker === sticker && this.mapping.revision >= this.stateGate.revision) return;
    this.mappingInflight = true;
    this.conn.request({op: 'get_mapping', sticker}).then(
      (m) => {
        if (m.sticker !== this.selectedSticker || !this.mappingGate.offer(m.revision)) return;
        this.mapping = m;
        this.showMapping();
      },
      (e) => {
        if (e.status === 409 || e.status === 404) {
          this.mapping = null;
          this.showMapping();
        }
      }).finally(() => {
      this.mappingInflight = false;
      if (this.mappingAgain) {
        this.mappingAgain = false;
        this.refreshMapping();
      }
    });
  }

  showMapping() {
    const m = this.mapping;
    this.image.setWire(m ? {vertices: m.vertices, faces: this.meshFaces} : null);
    if (this.shading === 'heat') {
      if (m) this.model.setHeat(m.distanceSum);
      else this.model.setHeat(new Array(this.model.numServerVertices ?? 0).fill(null));
    }
    this.refreshUi();
  }

  refreshMarkers() {
    const sticker = this.currentSticker();
    const markers = [];
    if (sticker && this.showMarkers) {
      const flagged = outlierConstraints(this.mappingInfo.get(sticker.id)?.residuals);
      this.constraintsOf(sticker).forEach((c, i) => {
        markers.push({key: c.id, label: String(i + 1), color: pairColor(i), point: c.mesh, image: c.image,
                      selected: c.id === this.selectedConstraint, flagged: flagged.has(c.id)});
      });
    }
    if (sticker && this.pending) {
      const i = sticker.constraints.length;
      markers.push({key: PENDING, label: String(i + 1), color: pairColor(i), point: this.pending.mesh, image: this.pending.image,
                    selected: true, pending: true});
    }
    this.model.setMarkers(markers);
    this.image.setMarkers(this.imageTab === 'photo' ? markers : []);
  }

  // -------------------------------------------------------------------------------------------
  // Uploads and downloads

  fetch(url, init = {}) {
    const headers = new Headers(init.headers ?? {});
    if (this.token) headers.set('Authorization', `Bearer ${this.token}`);
    return fetch(url, {...init, headers});
  }

  /// POSTs a file with upload progress; resolves {status, body (parsed JSON or text)}.
  upload(url, file, progress, headers = {}) {
    return new Promise((resolve, reject) => {
      const xhr = new XMLHttpRequest();
      xhr.open('POST', url);
      if (this.token) xhr.setRequestHeader('Authorization', `Bearer ${this.token}`);
      for (const [k, v] of Object.entries(headers)) xhr.setRequestHeader(k, v);
      progress.hidden = false;
      progress.value = 0;
      xhr.upload.onprogress = (e) => {
        if (e.lengthComputable) progress.value = e.loaded / e.total;
      };
      xhr.onload = () => {
        progress.hidden = true;
        let body = xhr.responseText;
        try {
          body = JSON.parse(body);
        } catch (e) {
          // not JSON
        }
        resolve({status: xhr.status, body});
      };
      xhr.onerror = () => {
        progress.hidden = true;
        reject(new Error('the upload failed: no answer from the server'));
      };
      xhr.send(file);
    });
  }

  problemText(res) {
    const detail = typeof res.body === 'object' && res.body ? res.body.detail ?? res.body.title : String(res.body).slice(0, 200);
    return `${detail} (HTTP ${res.status})`;
  }

  /// Uploads an image to the session's assets: the 201 answer, or null after a toast `what: why`.
  async uploadImage(file, what) {
    let res;
    try {
      res = await this.upload(`/v1/sessions/${this.sessionId}/images`, file, $('upload-progress'));
    } catch (e) {
      this.toast(`${what}: ${e.message}`);
      return null;
    }
    if (res.status === 201) return res;
    this.toast(`${what}: ${file.name}: ${this.problemText(res)}`);
    return null;
  }

  async addStickerFromFile(file) {
    if (!this.sessionId || !this.state) return this.toast('Open a session first.');
    if (file.type && !file.type.startsWith('image/')) return this.toast(`${file.name} is not an image (${file.type}).`);
    const res = await this.uploadImage(file, 'Photo not added');
    if (!res) return;
    const name = new TextDecoder().decode(new TextEncoder().encode(file.name).slice(0, 200)).replace(/\uFFFD$/, '');
    const ack = await this.sendOrToast(edits.addSticker(res.body.image, {name}), 'Sticker not added');
    if (!ack) return;
    if (findSticker(this.state, ack.created)) this.selectSticker(ack.created);
    else this.pendingSelect = ack.created;
  }

  /// A silhouette mask for the selected sticker: uploaded like a photo, then update_sticker.
  async setMaskFromFile(file) {
    const s = this.currentSticker();
    if (!s) return;
    const res = await this.uploadImage(file, 'Mask not set');
    if (!res) return;
    const photo = await this.photo(s.image).catch(() => null);
    if (photo && (photo.width !== res.body.width || photo.height !== res.body.height))
      return this.toast(`Mask not set: ${file.name} is ${res.body.width}×${res.body.height}, the photo ${photo.width}×${photo.height}.`);
    this.sendOrToast(edits.updateSticker(s.id, {mask: res.body.image}), 'Mask not set');
  }

  async newSessionFromFile(file) {
    const ext = (file.name.split('.').pop() || '').toLowerCase();
    const format = MODEL_EXTENSIONS.includes(ext) ? `&format=${ext}` : '';
    this.showProgress(`Uploading ${file.name}…`, 0);
    const bar = $('model-progress-bar');
    let res;
    try {
      res = await this.upload(`/v1/sessions?async=1${format}`, file, bar, {'X-Filename': file.name});
    } catch (e) {
      this.hideProgress();
      return this.toast(`Model not uploaded: ${e.message}`);
    }
    bar.hidden = false;
    if (res.status !== 202 && res.status !== 201) {
      this.hideProgress();
      return this.toast(`Model not accepted: ${file.name}: ${this.problemText(res)}`);
    }
    history.pushState(null, '', this.pageUrl(res.body.id));
    this.join(res.body.id);
    this.showProgress('Building the session…', 0);
  }

  async download(url, filename) {
    try {
      const res = await this.fetch(url);
      if (!res.ok) {
        const p = await res.json().catch(() => ({}));
        throw new Error(p.detail ?? `HTTP ${res.status}`);
      }
      const blob = await res.blob();
      const a = document.createElement('a');
      a.href = URL.createObjectURL(blob);
      a.download = filename;
      document.body.appendChild(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    } catch (e) {
      this.toast(`Export failed: ${e.message}`);
    }
  }

  // -------------------------------------------------------------------------------------------
  // UI

  installUi() {
    $('new-model').onclick = () => $('model-file').click();
    $('model-file').onchange = (e) => {
      const f = e.target.files[0];
      e.target.value = '';
      if (f) this.newSessionFromFile(f);
    };
    $('open-demo').onclick = async () => {
      const res = await this.fetch('/v1/demo').catch(() => null);
      if (!res || !res.ok) return this.toast('This server has no demo session.');
      const {session} = await res.json();
      history.pushState(null, '', this.pageUrl(session));
      this.join(session);
    };
    $('share').onclick = () => {
      const url = location.href;
      const done = () => this.toast(`Link copied: ${url}`, 'info');
      if (navigator.clipboard?.writeText) navigator.clipboard.writeText(url).then(done, () => this.toast(`Share this link: ${url}`, 'info'));
      else this.toast(`Share this link: ${url}`, 'info');
    };
    $('undo').onclick = () => this.undo();
    $('redo').onclick = () => this.redo();
    $('export-glb').onclick = () => this.sessionId && this.download(`/v1/sessions/${this.sessionId}/model.glb`, 'flexistickers.glb');
    $('export-png').onclick = () => this.sessionId && this.download(`/v1/sessions/${this.sessionId}/atlas?format=png`, 'flexistickers_atlas.png');
    $('help-button').onclick = () => $('help').showModal();
    $('fit-model').onclick = () => this.model.fit();
    $('fit-image').onclick = () => this.image.fit();
    $('add-sticker').onclick = () => $('sticker-file').click();
    $('sticker-file').onchange = (e) => {
      const f = e.target.files[0];
      e.target.value = '';
      if (f) this.addStickerFromFile(f);
    };
    for (const r of document.querySelectorAll('input[name="shading"]')) r.onchange = () => this.setShading(r.value);
    for (const r of document.querySelectorAll('input[name="image-tab"]')) r.onchange = () => this.setImageTab(r.value);
    $('show-wire').onchange = (e) => this.setShowWire(e.target.checked);
    $('show-markers').onchange = (e) => {
      this.showMarkers = e.target.checked;
      this.refreshMarkers();
    };
    const option = (id, field, read) => {
      $(id).onchange = () => {
        const s = this.currentSticker();
        if (!s) return;
        this.sendOrToast(edits.updateSticker(s.id, {[field]: read($(id))}), 'Option not changed');
      };
    };
    $('opt-mask').onclick = () => $('mask-file').click();
    $('mask-file').onchange = (e) => {
      const f = e.target.files[0];
      e.target.value = '';
      if (f) this.setMaskFromFile(f);
    };
    $('opt-mask-clear').onclick = () => {
      const s = this.currentSticker();
      if (s?.mask) this.sendOrToast(edits.updateSticker(s.id, {mask: null}), 'Mask not cleared');
    };
    option('opt-name', 'name', (el) => el.value);
    option('opt-mode', 'mode', (el) => el.value);
    option('opt-dbuffer', 'dbuffer', (el) => el.checked);
    option('opt-cull', 'local_cull', (el) => el.checked);
    option('opt-cull-cos', 'cull_cos', (el) => Number(el.value));

    // Drag and drop: a photo adds a sticker, a model file starts a session.
    let depth = 0;
    window.addEventListener('dragenter', (e) => {
      e.preventDefault();
      depth++;
      document.body.classList.add('drag-over');
    });
    window.addEventListener('dragleave', () => {
      if (--depth <= 0) (depth = 0), document.body.classList.remove('drag-over');
    });
    window.addEventListener('dragover', (e) => e.preventDefault());
    window.addEventListener('drop', (e) => {
      e.preventDefault();
      depth = 0;
      document.body.classList.remove('drag-over');
      const file = e.dataTransfer?.files?.[0];
      if (file) this.openDroppedFile(file);
    });

    window.addEventListener('keydown', (e) => this.onKey(e));
    window.addEventListener('popstate', () => {
      const s = new URLSearchParams(location.search).get('session');
      if (s && s !== this.sessionId) this.join(s);
    });
  }

  openDroppedFile(file) {
    const ext = (file.name.split('.').pop() || '').toLowerCase();
    if (MODEL_EXTENSIONS.includes(ext)) return this.newSessionFromFile(file);
    return this.addStickerFromFile(file);
  }

  onKey(e) {
    const t = e.target;
    const typing = t instanceof HTMLInputElement || t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement;
    if (e.key === 'Escape') return this.cancelPending();
    if (typing) return;
    const mod = e.ctrlKey || e.metaKey;
    const key = e.key.toLowerCase();
    if (mod && key === 'z') {
      e.preventDefault();
      return e.shiftKey ? this.redo() : this.undo();
    }
    if (mod && key === 'y') {
      e.preventDefault();
      return this.redo();
    }
    if (mod || e.altKey) return;
    if (e.key === 'Delete' || e.key === 'Backspace') {
      e.preventDefault();
      return this.deleteSelected();
    }
    if (e.key.startsWith('Arrow') && this.selectedConstraint) {
      e.preventDefault();
      const step = e.shiftKey ? 10 : 1;
      const [dx, dy] = {ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, -step], ArrowDown: [0, step]}[e.key];
      return this.nudge(dx, dy);
    }
    if (key === 'f') return this.model.fit(), this.image.fit();
    if (key === 'h') return this.setShading(this.shading === 'heat' ? 'texture' : 'heat');
    if (key === 'm') return this.setShowWire(!this.showWire);
    if (key === 'a') return this.setImageTab(this.imageTab === 'atlas' ? 'photo' : 'atlas');
    if (e.key === '?') return $('help').showModal();
  }

  setShading(mode) {
    this.shading = mode;
    for (const r of document.querySelectorAll('input[name="shading"]')) r.checked = r.value === mode;
    this.model.setShading(mode);
    if (mode === 'heat') {
      this.showMapping();
      this.refreshMapping();
    }
  }

  setShowWire(on) {
    this.showWire = on;
    $('show-wire').checked = on;
    this.image.setShowWire(on && this.imageTab === 'photo');
    this.refreshMapping();
  }

  setImageTab(tab) {
    this.imageTab = tab;
    for (const r of document.querySelectorAll('input[name="image-tab"]')) r.checked = r.value === tab;
    this.image.setInteractive(tab === 'photo');
    this.image.setShowWire(this.showWire && tab === 'photo');
    if (tab === 'atlas') {
      this.shownPhoto = null;
      this.image.setImage(this.atlasImage);
      this.image.setPlaceholder('No atlas frame yet.');
    } else {
      this.showSelectedPhoto();
    }
    this.refreshMarkers();
  }

  setStatus(state, text) {
    $('status').dataset.state = state;
    $('status-text').textContent = text;
  }

  banner(text) {
    const b = $('banner');
    b.hidden = !text;
    b.textContent = text ?? '';
  }

  showProgress(text, fraction) {
    $('model-progress').hidden = false;
    $('model-progress-text').textContent = `${text}${fraction > 0 ? ` ${Math.round(fraction * 100)}%` : ''}`;
    $('model-progress-bar').value = fraction;
  }
  hideProgress() {
    $('model-progress').hidden = true;
  }

  toast(text, kind = 'error') {
    const el = document.createElement('div');
    el.className = `toast ${kind}`;
    el.setAttribute('role', kind === 'error' ? 'alert' : 'status');
    el.dataset.testid = 'toast';
    el.textContent = text;
    $('toasts').appendChild(el);
    while ($('toasts').children.length > 4) $('toasts').firstChild.remove();
    setTimeout(() => el.remove(), kind === 'error' ? 9000 : 5000);
  }

  busy() {
    if (!this.state || !this.state.stickers.length) return false;
    // Moves not yet in the server's state, frames behind the edits, or only a preview on screen.
    return this.drags.size > 0 || this.latestRevision > this.frameGate.revision ||
        (this.frameGate.revision >= 0 && this.frameGate.preview);
  }

  refreshUi() {
    const connected = this.conn?.connected ?? false;
    for (const id of ['undo', 'redo', 'export-glb', 'export-png', 'share', 'add-sticker']) $(id).disabled = !this.sessionId || !this.state;
    const work = $('status-work');
    const busy = this.busy();
    work.dataset.busy = String(busy);
    work.textContent = !this.state ? '' : busy ? 'recomputing…' : 'up to date';
    $('status-latency').textContent = this.stats.lastLatencyMs !== null ? `frame ${this.stats.lastLatencyMs} ms` : '';
    $('status-revision').textContent = this.state ? `rev ${this.stateGate.revision}` : '';
    if (!connected && this.state) work.textContent = 'offline: edits wait';
    this.renderStickerList();
    this.renderStickerOptions();
  }

  renderStickerList() {
    const list = $('sticker-list');
    const stickers = this.state?.stickers ?? [];
    // Rebuilt only when what it shows changed: a rebuild between a button's press and release
    // would swallow the click (frames arrive many times a second during drags).
    const signature = JSON.stringify([this.selectedSticker, [...this.unpainted], stickers.map((s) => [s.id, s.name, s.mode, s.constraints.length])]);
    if (signature === this.stickerListSignature) return;
    this.stickerListSignature = signature;
    list.replaceChildren();
    stickers.forEach((s, i) => {
      const li = document.createElement('li');
      li.dataset.sticker = s.id;
      if (s.id === this.selectedSticker) li.classList.add('selected');
      const name = document.createElement('span');
      name.className = 'name';
      name.textContent = `${s.name || s.id}`;
      const problem = this.unpainted.get(s.id);
      name.title = problem ? `not painted: ${problem}` : `${s.id}: ${s.constraints.length} constraints, ${s.mode}; paint order ${i + 1} (later ones on top)`;
      if (problem) name.textContent += ' ⚠';
      li.append(name);
      const button = (label, title, fn, disabled = false) => {
        const b = document.createElement('button');
        b.textContent = label;
        b.title = title;
        b.disabled = disabled;
        b.onclick = (e) => {
          e.stopPropagation();
          fn();
        };
        li.append(b);
      };
      button('↑', 'Paint later (on top)', () => this.sendOrToast(edits.moveSticker(s.id, i + 1), 'Not moved'), i === stickers.length - 1);
      button('↓', 'Paint earlier (below)', () => this.sendOrToast(edits.moveSticker(s.id, i - 1), 'Not moved'), i === 0);
      button('✎', 'Rename', () => this.renameSticker(s));
      button('✕', 'Delete this sticker', () => {
        if (confirm(`Delete the sticker "${s.name || s.id}" and its ${s.constraints.length} constraints? (Undo brings it back.)`))
          this.sendOrToast(edits.removeSticker(s.id), 'Not deleted');
      });
      li.onclick = () => this.selectSticker(s.id);
      li.ondblclick = () => this.renameSticker(s);
      list.append(li);
    });
    // Top of the list = painted last = on top.
    list.replaceChildren(...[...list.children].reverse());
  }

  renameSticker(s) {
    const name = prompt('Sticker name', s.name);
    if (name === null || name === s.name) return;
    this.sendOrToast(edits.updateSticker(s.id, {name}), 'Not renamed');
  }

  renderStickerOptions() {
    const s = this.currentSticker();
    $('sticker-options').hidden = !s;
    if (!s) return;
    const set = (id, fn) => {
      if (document.activeElement !== $(id)) fn($(id));
    };
    set('opt-name', (el) => (el.value = s.name));
    set('opt-mode', (el) => (el.value = MODES.includes(s.mode) ? s.mode : DEFAULT_MODE));
    const used = this.mappingInfo.get(s.id)?.mode;
    $('opt-mode-used').textContent = used && used !== s.mode ? `using ${used}` : '';
    set('opt-dbuffer', (el) => (el.checked = s.dbuffer));
    set('opt-cull', (el) => (el.checked = s.local_cull));
    set('opt-cull-cos', (el) => (el.value = s.cull_cos));
    $('opt-cull-cos').disabled = !s.local_cull;
    $('opt-mask-state').textContent = s.mask ? 'set' : 'none';
    $('opt-mask-clear').disabled = !s.mask;
    const constraints = this.constraintsOf(s);
    $('constraint-count').textContent = `(${constraints.length})`;
    const list = $('constraint-list');
    const info = this.mappingInfo.get(s.id);
    const signature = JSON.stringify([s.id, this.selectedConstraint, constraints, info?.residuals ?? null]);
    if (signature !== this.constraintListSignature) this.renderConstraintList(s, constraints, list);
    this.constraintListSignature = signature;
    this.renderHint(s, constraints);
  }

  renderConstraintList(s, constraints, list) {
    const residuals = this.mappingInfo.get(s.id)?.residuals ?? {};
    const flagged = outlierConstraints(residuals);
    list.replaceChildren(...constraints.map((c, i) => {
      const li = document.createElement('li');
      li.dataset.constraint = c.id;
      if (c.id === this.selectedConstraint) li.classList.add('selected');
      const sw = document.createElement('span');
      sw.className = 'swatch';
      sw.style.background = pairColor(i);
      sw.textContent = String(i + 1);
      const where = document.createElement('span');
      where.className = 'where';
      const mesh = c.mesh.vertex !== undefined ? `vertex ${c.mesh.vertex}` : `face ${c.mesh.face}`;
      where.textContent = `${mesh} → (${c.image[0].toFixed(1)}, ${c.image[1].toFixed(1)})`;
      const r = residuals[c.id];
      if (Number.isFinite(r)) where.title = `leave-one-out residual ${r.toFixed(1)} px (this pair predicted from the others)`;
      if (flagged.has(c.id)) {
        li.classList.add('outlier');
        const badge = document.createElement('span');
        badge.className = 'outlier-badge';
        badge.textContent = `⚠ ${r.toFixed(0)} px`;
        badge.title = 'This pair disagrees with the others far more than they do with each other: likely a mis-click. Drag either end to fix it.';
        where.append(' ', badge);
      }
      const del = document.createElement('button');
      del.textContent = '✕';
      del.title = 'Delete this pair (Delete)';
      del.onclick = (e) => {
        e.stopPropagation();
        this.sendOrToast(edits.deleteConstraint(s.id, c.id), 'Delete refused');
      };
      li.append(sw, where, del);
      li.onclick = () => this.selectConstraint(c.id);
      return li;
    }));
  }

  renderHint(s, constraints) {
    const need = s.mode === 'global-perspective' ? 6 : 3;
    let hint;
    if (this.pending?.mesh && !this.pending.image) hint = 'Now click the same point on the photo (Esc cancels).';
    else if (this.pending?.image && !this.pending.mesh) hint = 'Now click the same point on the model (Esc cancels).';
    else if (constraints.length < need) hint = `Click a point on the model, then the same point on the photo. ${need - constraints.length} more pair(s) needed for a mapping.`;
    else hint = 'Drag a numbered point to adjust; click the model or photo to add a pair.';
    const problem = this.unpainted.get(s.id);
    $('place-hint').textContent = problem ? `${hint} Not painted: ${problem}.` : hint;
  }

  /// A summary for tests and debugging.
  debug() {
    const s = this.currentSticker();
    return {
      session: this.sessionId,
      connected: this.conn?.connected ?? false,
      revision: this.stateGate.revision,
      latestRevision: this.latestRevision,
      frameRevision: this.frameGate.revision,
      framePreview: this.frameGate.preview,
      busy: this.busy(),
      meshLoaded: this.model.hasMesh,
      stickers: this.state?.stickers.length ?? 0,
      selectedSticker: this.selectedSticker,
      constraints: s ? s.constraints.length : 0,
      pending: this.pending ? {mesh: !!this.pending.mesh, image: !!this.pending.image} : null,
      dragsInFlight: this.drags.size,
      mappingRevision: this.mapping?.revision ?? null,
      photoShown: !!this.image.image,
      ...this.stats,
    };
  }
}

const app = new App();
app.start();
