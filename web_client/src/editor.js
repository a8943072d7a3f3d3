// The editor's state, in one place, and the signals that say what changed (after the three.js
// editor's `Editor`: one object with named signals; the panels and views subscribe). The server
// owns the session: this is what the page has seen of it (state, revisions, the last frame, the
// mapping), what the user has selected or is placing, the local drags not yet in the server's
// state, and the view options. Every mutable field is declared here: the page-wide ones in the
// constructor, the per-session ones in resetSession(). Modules keep only their own render caches.
// No DOM and no three.js: runs in node too (tests/web_client/editor.test.mjs).
import {FORMAT_PNG, FrameGate, RevisionGate, findSticker} from './protocol.js';
import {signalSet} from './signal.js';

/// Every signal, with what it carries. Listeners read the rest from the editor.
export const SIGNALS = [
  'sessionChanged',     // (id) another session joined (or none): everything per session was reset
  'connectionChanged',  // ({state, text}) connecting / open / reconnecting / closed / deleted
  'stateChanged',       // (revision) a server state was applied; the selection may have followed it
  'selectionChanged',   // ({sticker}) the selected sticker (sticker: true), pair or pair being placed changed
  'overridesChanged',   // () a local drag moved, or its override was dropped (the server caught up)
  'editAcknowledged',   // (revision) the server acknowledged an edit: latestRevision may be newer
  'frameShown',         // (frame) an atlas frame is now the one on screen (atlasImage, stats, unpainted)
  'meshLoaded',         // () the session's mesh is in the model view (meshFaces)
  'mappingChanged',     // (mapping | null) the selected sticker's mapping T and F changed
  'viewChanged',        // ([names]) view options changed: shading, imageTab, showWire, showMarkers
  'toast',              // (text, kind) a message for the user: 'error' or 'info'
  'bannerChanged',      // (text | null) the banner under the header
  'progressChanged',    // ({text, fraction} | null) the model pane's progress (build, upload, load)
];

/// The fewest constraint pairs per mapping mode, used only when the server's hello does not say:
/// a copy of core/mapping/constraint.cpp minimumConstraints() (6 for global-perspective, 3 for
/// every other mode). The server's own numbers, when its hello carries them as
/// `"modes": {"<mode>": {"min_constraints": n}, ...}`, win (see minConstraints).
export const FALLBACK_MIN_CONSTRAINTS = Object.freeze({'global-perspective': 6});
const FALLBACK_MIN_CONSTRAINTS_OTHER = 3;

/// The fewest pairs `mode` needs for a mapping: the server's (hello.modes[mode].min_constraints)
/// when its hello lists it, else the fallback copy above.
export function minConstraints(mode, hello) {
  const n = hello?.modes?.[mode]?.min_constraints;
  if (Number.isInteger(n) && n >= 0) return n;
  return FALLBACK_MIN_CONSTRAINTS[mode] ?? FALLBACK_MIN_CONSTRAINTS_OTHER;
}

/// How many acknowledged edits are kept for the edit-to-frame latency.
const EDIT_TIMES_KEPT = 200;
/// How many frames the frame log keeps.
const FRAME_LOG_KEPT = 100;

export class Editor {
  /// `token`: the access token of the page's link (REST and WebSocket), '' for none.
  constructor({token = ''} = {}) {
    this.signals = signalSet(SIGNALS);
    this.token = token;
    this.sessionId = null;
    this.conn = null;  // the SessionConnection of the session shown (session.js)
    // The views (model_view.js, image_view.js), set by app.js; the editor only reads hasMesh and
    // image for debug(), and tests reach them as window.flexi.model / .image.
    this.model = null;
    this.image = null;
    // Connection, banner and progress as shown (status_bar.js draws them).
    this.connection = {state: 'connecting', text: 'connecting…'};
    this.banner = null;
    this.progress = null;
    // View options (views.js, markers.js, mapping.js).
    this.shading = 'texture';  // 'texture' | 'heat' | 'plain'
    this.imageTab = 'photo';   // 'photo' | 'atlas'
    this.showWire = false;     // the mapping overlay on the photo
    this.showMarkers = true;
    // Frame statistics for debug(), the status line and bench/browser_drag_latency.mjs.
    this.stats = {framesShown: 0, previewsShown: 0, fullShown: 0, framesDropped: 0, lastLatencyMs: null, lastFrame: null, errors: [], frameLog: []};
    this.resetSession();
    // No field is added anywhere else: assigning an undeclared one throws (modules are strict).
    Object.seal(this);
  }

  /// Forgets everything of the session shown (not the page's options and counters).
  resetSession() {
    this.state = null;          // the server's session state shown: {stickers: [...], next_id}
    this.hello = null;          // the last hello message
    this.stateGate = new RevisionGate();
    this.frameGate = new FrameGate();
    this.mappingGate = new RevisionGate();
    this.latestRevision = -1;   // the newest revision acknowledged or seen
    this.selectedSticker = null;
    this.selectedConstraint = null;
    this.pending = null;        // a pair being placed: {mesh?, image?, sending?, created?}
    this.pendingSelect = null;  // a sticker to select once the state has it (just added)
    this.overrides = new Map(); // "s/c" -> {mesh?, image?, drag}: local drags not yet in the server's state
    this.drags = new Map();     // "s/c" -> {inflight, latest, ackRevision} (edit_sync.js)
    this.editTimes = [];        // [{revision, sentAt}] for the frame latency
    this.photos = new Map();    // asset -> Promise<ImageBitmap> (rest.js)
    this.atlasImage = null;     // the atlas frame on screen (ImageBitmap)
    this.atlasPreview = false;  // whether it is a preview
    this.mapping = null;        // the selected sticker's `mapping` reply, or null
    this.meshAsset = null;      // the asset of the mesh in the model view
    this.meshFaces = null;      // server vertex ids, 3 per face (Int32Array)
    this.unpainted = new Map(); // sticker -> problem, from the last frame
    this.mappingInfo = new Map(); // sticker -> {mode, residuals}, from the last frame
  }

  // -------------------------------------------------------------------------------------------
  // The session

  /// Starts showing session `id` (null: none): resets the per-session state.
  beginSession(id) {
    this.resetSession();
    this.stats.lastLatencyMs = null;
    this.stats.frameLog = [];
    this.sessionId = id;
    this.signals.sessionChanged.dispatch(id);
  }

  setConnection(state, text) {
    this.connection = {state, text};
    this.signals.connectionChanged.dispatch(this.connection);
  }

  /// A hello (joined, or joined again): its state is taken even when the page has seen a newer
  /// one of this session, and a hello behind the frame shown (the server lost or replaced its
  /// store) resets the frame and state gates.
  applyHello(m) {
    if (m.revision < this.frameGate.revision) {
      this.frameGate.reset();
      this.stateGate.reset();
    }
    this.hello = m;
    this.stateGate.revision = Math.min(this.stateGate.revision, m.revision);
    return this.applyState(m.revision, m.state);
  }

  /// Takes a server state unless an older one than what is shown; then the selection follows it:
  /// a sticker just added is selected once it is there; a selected sticker that is gone gives way
  /// to the top one (painted last); a pair just placed is selected once it is there; a selected
  /// pair that is gone is deselected. Local drags the server has caught up with are dropped.
  /// Returns whether the state was taken.
  applyState(revision, state) {
    if (!this.stateGate.offer(revision)) return false;
    this.state = state;
    this.latestRevision = Math.max(this.latestRevision, revision);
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
      this.forgetMapping();
    }
    const sticker = this.currentSticker();
    if (this.pending?.created && sticker?.constraints.some((c) => c.id === this.pending.created)) {
      this.selectedConstraint = this.pending.created;
      this.pending = null;
    }
    if (this.selectedConstraint && !sticker?.constraints.some((c) => c.id === this.selectedConstraint))
      this.selectedConstraint = null;
    this.signals.stateChanged.dispatch(revision);
    return true;
  }

  /// The server acknowledged an edit sent at `sentAt` (performance.now() ms) with `revision`.
  acknowledge(revision, sentAt) {
    this.latestRevision = Math.max(this.latestRevision, revision);
    this.editTimes.push({revision, sentAt});
    if (this.editTimes.length > EDIT_TIMES_KEPT) this.editTimes.shift();
    this.signals.editAcknowledged.dispatch(revision);
  }

  /// An atlas frame (the connection's frame event, past the FrameGate) is on screen as `bitmap`
  /// at time `now` (ms): the stats, what it says per sticker (unpainted, mode and residuals), and
  /// the latency from the newest edit it shows.
  showFrame(frame, bitmap, now) {
    this.atlasImage = bitmap;
    this.atlasPreview = frame.preview;
    this.stats.framesShown++;
    if (frame.preview) this.stats.previewsShown++;
    else this.stats.fullShown++;
    this.stats.lastFrame = {revision: frame.revision, preview: frame.preview, format: frame.format === FORMAT_PNG ? 'png' : 'jpeg', width: frame.width, height: frame.height, seconds: frame.info.seconds};
    this.unpainted = new Map((frame.info.unpainted ?? []).map((u) => [u.sticker, u.problem]));
    // Per sticker: the mode that painted it and each pair's leave-one-out residual (a mis-click stands out).
    this.mappingInfo = new Map((frame.info.mappings ?? []).map((m) => [m.sticker, m]));
    const shown = this.editTimes.filter((e) => e.revision <= frame.revision);
    let latency = null;
    if (shown.length) {
      const newest = shown[shown.length - 1];
      latency = Math.round(now - newest.sentAt);
      this.stats.lastLatencyMs = latency;
      // The newest stays for the full frame of the same revision that follows a preview.
      this.editTimes = this.editTimes.filter((e) => e.revision >= newest.revision);
    }
    // Edit -> frame on screen, per frame (for the status line, tests and tuning).
    this.stats.frameLog.push({revision: frame.revision, preview: frame.preview, paintMs: Math.round(frame.info.seconds * 1000), latencyMs: latency});
    if (this.stats.frameLog.length > FRAME_LOG_KEPT) this.stats.frameLog.shift();
    this.signals.frameShown.dispatch(frame);
  }

  /// A frame was not shown (an older one, or a newer one won while it was decoded).
  dropFrame() {
    this.stats.framesDropped++;
  }

  /// The mesh of `asset` is in the model view; `faces`: its server vertex ids, 3 per face.
  setMesh(asset, faces) {
    this.meshAsset = asset;
    this.meshFaces = faces;
    this.signals.meshLoaded.dispatch();
  }

  setMapping(mapping) {
    this.mapping = mapping;
    this.signals.mappingChanged.dispatch(mapping);
  }

  forgetMapping() {
    this.mapping = null;
    this.mappingGate.reset();
  }

  // -------------------------------------------------------------------------------------------
  // Selection

  currentSticker() {
    return findSticker(this.state, this.selectedSticker);
  }

  selectSticker(id) {
    if (id === this.selectedSticker) return;
    this.selectedSticker = id;
    this.selectedConstraint = null;
    this.pending = null;
    this.forgetMapping();
    this.signals.selectionChanged.dispatch({sticker: true});
  }

  /// Selects sticker `id` now when the state has it, else once a state brings it.
  selectWhenPresent(id) {
    if (findSticker(this.state, id)) this.selectSticker(id);
    else this.pendingSelect = id;
  }

  /// Selects a pair (null: none); a pair being placed is dropped.
  selectConstraint(id) {
    this.selectedConstraint = id;
    this.pending = null;
    this.signals.selectionChanged.dispatch({sticker: false});
  }

  /// The pair being placed ({mesh?, image?, ...} or null); placing deselects the selected pair.
  setPending(pending) {
    this.pending = pending;
    if (pending) this.selectedConstraint = null;
    this.signals.selectionChanged.dispatch({sticker: false});
  }

  /// Esc: drops the pair being placed and the selection of a pair.
  cancelPending() {
    this.pending = null;
    this.selectedConstraint = null;
    this.signals.selectionChanged.dispatch({sticker: false});
  }

  // -------------------------------------------------------------------------------------------
  // Local drags

  static dragKey(sticker, constraint) {
    return `${sticker}/${constraint}`;
  }

  /// Shows a pair's end at a local position until the server's state has it.
  setOverride(key, fields) {
    this.overrides.set(key, {...this.overrides.get(key), ...fields});
    this.signals.overridesChanged.dispatch();
  }

  /// The server has the drag (or refused it): its state is what is shown again.
  dropDrag(key) {
    this.drags.delete(key);
    this.overrides.delete(key);
    this.signals.overridesChanged.dispatch();
  }

  /// The sticker's constraints with the local drags applied.
  constraintsOf(sticker) {
    return sticker.constraints.map((c) => {
      const o = this.overrides.get(Editor.dragKey(sticker.id, c.id));
      return o ? {...c, ...o} : c;
    });
  }

  // -------------------------------------------------------------------------------------------
  // View options and messages

  /// Changes view options ({shading?, imageTab?, showWire?, showMarkers?}); signals the ones
  /// that changed.
  setView(options) {
    const changed = [];
    for (const name of ['shading', 'imageTab', 'showWire', 'showMarkers']) {
      if (options[name] === undefined || options[name] === this[name]) continue;
      this[name] = options[name];
      changed.push(name);
    }
    if (changed.length) this.signals.viewChanged.dispatch(changed);
  }

  toast(text, kind = 'error') {
    this.signals.toast.dispatch(text, kind);
  }

  setBanner(text) {
    this.banner = text ?? null;
    this.signals.bannerChanged.dispatch(this.banner);
  }

  /// The model pane's progress: `text` with `fraction` in [0, 1]; null hides it.
  setProgress(text, fraction = 0) {
    this.progress = text === null ? null : {text, fraction};
    this.signals.progressChanged.dispatch(this.progress);
  }

  // -------------------------------------------------------------------------------------------
  // Derived

  minConstraints(mode) {
    return minConstraints(mode, this.hello);
  }

  /// Moves not yet in the server's state, frames behind the edits, or only a preview on screen.
  busy() {
    if (!this.state || !this.state.stickers.length) return false;
    return this.drags.size > 0 || this.latestRevision > this.frameGate.revision ||
        (this.frameGate.revision >= 0 && this.frameGate.preview);
  }

  /// A summary for tests and debugging (web_client/README.md, "Test hooks").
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
      meshLoaded: this.model?.hasMesh ?? false,
      stickers: this.state?.stickers.length ?? 0,
      selectedSticker: this.selectedSticker,
      constraints: s ? s.constraints.length : 0,
      pending: this.pending ? {mesh: !!this.pending.mesh, image: !!this.pending.image} : null,
      dragsInFlight: this.drags.size,
      mappingRevision: this.mapping?.revision ?? null,
      photoShown: !!this.image?.image,
      ...this.stats,
    };
  }
}
