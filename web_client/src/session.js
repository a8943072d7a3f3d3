// Which session the page shows and what its WebSocket brings: `?session=` (else the demo, GET
// /v1/demo), joining (a SessionConnection per session), the connection's status (and, when it
// cannot open, why: a browser cannot see the HTTP status of a refused upgrade), hello, the mesh
// frame into the model view, atlas frames past the FrameGate (asked before decoding and again
// after), states. Owns the Demo and Share link buttons and the page's history.
import {SessionConnection, mimeOfFormat, sessionSocketUrl} from './protocol.js';

const $ = (id) => document.getElementById(id);

export class SessionLink {
  /// `model`, `image`: the views (the mesh goes into the model view; the photo view shows why
  /// there is nothing to show).
  constructor(editor, {rest, model, image}) {
    this.editor = editor;
    this.rest = rest;
    this.model = model;
    this.image = image;
    this.install();
  }

  install() {
    $('open-demo').onclick = async () => {
      const res = await this.rest.fetch('/v1/demo').catch(() => null);
      if (!res || !res.ok) return this.editor.toast('This server has no demo session.');
      const {session} = await res.json();
      this.open(session);
    };
    $('share').onclick = () => {
      const url = location.href;
      const done = () => this.editor.toast(`Link copied: ${url}`, 'info');
      if (navigator.clipboard?.writeText) navigator.clipboard.writeText(url).then(done, () => this.editor.toast(`Share this link: ${url}`, 'info'));
      else this.editor.toast(`Share this link: ${url}`, 'info');
    };
    window.addEventListener('popstate', () => {
      const s = new URLSearchParams(location.search).get('session');
      if (s && s !== this.editor.sessionId) this.join(s);
    });
  }

  /// The page's link to a session (with the token when the page has one).
  pageUrl(session) {
    const p = new URLSearchParams();
    p.set('session', session);
    if (this.editor.token) p.set('token', this.editor.token);
    return `${location.pathname}?${p}`;
  }

  /// The session of the page's link, else the demo, else a page that says how to start.
  async start() {
    const e = this.editor;
    const session = new URLSearchParams(location.search).get('session');
    if (session) return this.join(session);
    try {
      const res = await this.rest.fetch('/v1/demo');
      if (res.ok) {
        const {session: demo} = await res.json();
        history.replaceState(null, '', this.pageUrl(demo));
        return this.join(demo);
      }
      if (res.status === 401) {
        const text = e.token ? 'The access token in this link is not accepted by the server.'
                             : 'This server needs an access token: open the link with ?token=… added.';
        e.setBanner(text);
        return this.showStart(text);
      }
    } catch (err) {
      // No server answer: say so below.
    }
    this.showStart('Upload a model to start (New model…, or drop a file here).');
  }

  showStart(text) {
    this.image.setPlaceholder(text);
    this.editor.setConnection('closed', 'no session');
  }

  /// Opens a session as a new history entry.
  open(id) {
    history.pushState(null, '', this.pageUrl(id));
    this.join(id);
  }

  join(id) {
    const e = this.editor;
    if (e.conn) e.conn.close();
    e.conn = null;
    e.beginSession(id);
    this.image.setImage(null);
    this.image.setPlaceholder('Connecting…');
    const conn = new SessionConnection(sessionSocketUrl(location, id, e.token));
    e.conn = conn;
    conn.on('status', (s) => this.onStatus(conn, s));
    conn.on('progress', (m) => e.setProgress(`Building the session: ${m.stage}`, m.fraction));
    conn.on('hello', (m) => this.onHello(m));
    conn.on('mesh', (f) => this.onMesh(f));
    conn.on('frame', (f) => this.onFrame(f));
    conn.on('state', (m) => e.applyState(m.revision, m.state));
    conn.on('error', (m) => e.toast(`Server: ${m.message}`));
    conn.on('protocol-error', (err) => e.toast(`Protocol: ${err.message}`));
    conn.connect();
  }

  onStatus(conn, s) {
    const e = this.editor;
    if (conn !== e.conn) return;
    if (s.state === 'open') {
      e.setConnection('open', 'connected');
      e.setBanner(null);
    } else if (s.state === 'reconnecting') {
      e.setConnection('reconnecting', 'reconnecting…');
      if (s.attempt > 0) {
        e.setBanner(`Connection lost${s.reason ? ` (${s.reason})` : ''}. Reconnecting (attempt ${s.attempt})… Your edits are kept and sent when the connection is back.`);
        this.probeSession(conn);
      }
    } else if (s.state === 'connecting') {
      e.setConnection('connecting', 'connecting…');
    } else if (s.state === 'deleted') {
      e.setProgress(null);
      e.setConnection('closed', 'session deleted');
      e.setBanner(`This session was deleted${s.reason ? ` (${s.reason})` : ''}. Upload a model (New model…) or open the demo.`);
    }
  }

  // Why does the WebSocket not open? Asks the session's REST resource.
  async probeSession(conn) {
    const e = this.editor;
    let res;
    try {
      res = await this.rest.fetch(`/v1/sessions/${e.sessionId}`);
    } catch (err) {
      return;  // the server is down: keep retrying
    }
    if (conn !== e.conn || res.status === 200 || res.status === 202) return;
    const problem = await res.json().catch(() => ({}));
    if (res.status === 404 || res.status === 422 || res.status === 401 || res.status === 400) {
      conn.close();
      e.setProgress(null);
      const what = res.status === 404 ? `Session ${e.sessionId} does not exist on this server.` : `Cannot open the session: ${problem.detail ?? res.statusText}`;
      e.setBanner(`${what} Upload a model (New model…) or open the demo.`);
      e.setConnection('closed', 'not connected');
      this.image.setPlaceholder(what);
    }
  }

  onHello(m) {
    const e = this.editor;
    e.setProgress(null);
    e.applyHello(m);
    if (m.mesh.asset !== e.meshAsset) e.setProgress('Loading the model…', 0);
  }

  async onMesh(frame) {
    const e = this.editor;
    const asset = e.hello?.mesh?.asset ?? null;
    if (asset && asset === e.meshAsset && this.model.hasMesh) return;  // a reconnect: same mesh
    try {
      await this.model.setMesh(frame.payload);
    } catch (err) {
      e.toast(`Cannot show the model: ${err.message}`);
      return;
    }
    const faces = this.model.mesh.geometry.index.count / 3;
    const meshFaces = new Int32Array(3 * faces);
    for (let f = 0; f < faces; f++) {
      const corners = this.model.faceCorners(f);
      for (let k = 0; k < 3; k++) meshFaces[3 * f + k] = this.model.serverVertexOf(corners[k]);
    }
    e.setProgress(null);
    e.setMesh(asset, meshFaces);
  }

  async onFrame(frame) {
    const e = this.editor;
    if (!e.frameGate.offer(frame.revision, frame.preview)) return e.dropFrame();
    let bitmap;
    try {
      const blob = new Blob([frame.payload], {type: mimeOfFormat(frame.format)});
      bitmap = await createImageBitmap(blob, {premultiplyAlpha: 'none', colorSpaceConversion: 'none'});
    } catch (err) {
      e.toast(`Cannot decode an atlas frame: ${err.message}`);
      return;
    }
    // Decoding took time: a newer frame may have been shown meanwhile.
    if (!e.frameGate.accept(frame.revision, frame.preview)) return e.dropFrame();
    e.showFrame(frame, bitmap, performance.now());
  }
}
