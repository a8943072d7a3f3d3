// The 2D view: a sticker's photo (or the atlas) with pan/zoom/fit, the constraints' image ends as
// numbered markers, and the mapping overlay: the mesh projected by T drawn as a wireframe on the
// photo (paper Fig. 1c). Draws only when something changed. No three.js: the markers come from
// markers.js, shared with the model view.
import {drawMarker, nearestMarker} from './markers.js';

const CLICK_SLOP_PX = 4;

export class ImageView {
  /// Callbacks: onPick([x, y]) a click on the image (pixels of the image), onMarkerDown(key),
  /// onMarkerDrag(key, [x, y]), onMarkerUp(key).
  constructor(container, callbacks) {
    this.container = container;
    this.cb = callbacks;
    this.canvas = document.createElement('canvas');
    this.canvas.dataset.testid = 'image-canvas';
    container.appendChild(this.canvas);
    this.image = null;  // ImageBitmap / canvas
    this.markers = [];
    this.wire = null;  // {vertices: [[x, y]...] per server vertex, faces: Int32Array of server vertex ids}
    this.showWire = false;
    this.view = {scale: 1, x: 0, y: 0};
    this.fitted = false;
    this.interactive = true;
    this.pending = false;
    this.placeholder = '';
    this.draws = 0;  // frames drawn (the browser test checks none while idle)
    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(container);
    this.installHandlers();
    this.resize();
  }

  /// Shows an image; `keepView` keeps pan/zoom when it has the same size (a new atlas frame).
  setImage(image, {keepView = false} = {}) {
    const sameSize = this.image && image && this.image.width === image.width && this.image.height === image.height;
    this.image = image;
    if (!(keepView && sameSize)) this.fitted = false;
    this.requestDraw();
  }
  setPlaceholder(text) {
    this.placeholder = text;
    this.requestDraw();
  }
  setMarkers(markers) {
    this.markers = markers;
    this.requestDraw();
  }
  setWire(wire) {
    this.wire = wire;
    this.requestDraw();
  }
  setShowWire(on) {
    this.showWire = on;
    this.requestDraw();
  }
  setInteractive(on) {
    this.interactive = on;
  }

  fit() {
    if (!this.image) return;
    const w = this.container.clientWidth, h = this.container.clientHeight;
    const scale = Math.min(w / this.image.width, h / this.image.height) * 0.96;
    this.view = {scale, x: (w - this.image.width * scale) / 2, y: (h - this.image.height * scale) / 2};
    this.fitted = true;
    this.requestDraw();
  }

  resize() {
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    const w = Math.max(1, this.container.clientWidth), h = Math.max(1, this.container.clientHeight);
    this.canvas.width = Math.round(w * dpr);
    this.canvas.height = Math.round(h * dpr);
    this.canvas.style.width = `${w}px`;
    this.canvas.style.height = `${h}px`;
    this.fitted = false;
    this.requestDraw();
  }

  toImage(clientX, clientY) {
    const r = this.canvas.getBoundingClientRect();
    return [(clientX - r.left - this.view.x) / this.view.scale, (clientY - r.top - this.view.y) / this.view.scale];
  }
  /// Client coordinates of an image point (for tests and tools).
  toClient([x, y]) {
    const r = this.canvas.getBoundingClientRect();
    return {x: r.left + this.view.x + x * this.view.scale, y: r.top + this.view.y + y * this.view.scale};
  }
  inside([x, y]) {
    return this.image && x >= 0 && y >= 0 && x <= this.image.width && y <= this.image.height;
  }

  requestDraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  draw() {
    if (this.image && !this.fitted) this.fit();
    const ctx = this.canvas.getContext('2d');
    const dpr = this.canvas.width / Math.max(1, this.container.clientWidth);
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = '#1d1f24';
    ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    if (!this.image) {
      ctx.fillStyle = '#8a8f99';
      ctx.font = '14px system-ui, sans-serif';
      ctx.textAlign = 'center';
      ctx.fillText(this.placeholder, this.container.clientWidth / 2, this.container.clientHeight / 2);
      return;
    }
    const {scale, x, y} = this.view;
    ctx.imageSmoothingEnabled = scale < 2;
    ctx.drawImage(this.image, x, y, this.image.width * scale, this.image.height * scale);
    if (this.showWire && this.wire) this.drawWire(ctx);
    for (const m of this.markers) {
      if (!m.image) continue;
      drawMarker(ctx, x + m.image[0] * scale, y + m.image[1] * scale, m);
    }
    this.draws++;
  }

  drawWire(ctx) {
    const {scale, x, y} = this.view;
    const {vertices, faces} = this.wire;
    ctx.save();
    ctx.strokeStyle = 'rgba(80, 255, 200, 0.55)';
    ctx.lineWidth = 0.6;
    ctx.beginPath();
    const X = (v) => x + vertices[v][0] * scale, Y = (v) => y + vertices[v][1] * scale;
    // At most ~100K faces (every k-th beyond): enough to see the mapping, and a redraw stays fast.
    const stride = 3 * Math.max(1, Math.ceil(faces.length / 3 / 100_000));
    for (let f = 0; f < faces.length; f += stride) {
      const a = faces[f], b = faces[f + 1], c = faces[f + 2];
      if (!vertices[a] || !vertices[b] || !vertices[c]) continue;
      ctx.moveTo(X(a), Y(a));
      ctx.lineTo(X(b), Y(b));
      ctx.lineTo(X(c), Y(c));
      ctx.closePath();
    }
    ctx.stroke();
    ctx.restore();
  }

  markerAt(clientX, clientY) {
    const r = this.canvas.getBoundingClientRect();
    const {scale, x, y} = this.view;
    const onScreen = this.markers.filter((m) => m.image && !m.pending).map((m) => ({key: m.key, x: x + m.image[0] * scale, y: y + m.image[1] * scale}));
    return nearestMarker(onScreen, clientX - r.left, clientY - r.top);
  }

  installHandlers() {
    const el = this.canvas;
    let press = null;
    el.addEventListener('pointerdown', (e) => {
      if (e.button !== 0 && e.button !== 1) return;
      el.setPointerCapture(e.pointerId);
      const key = this.interactive && e.button === 0 ? this.markerAt(e.clientX, e.clientY) : null;
      press = {x: e.clientX, y: e.clientY, key, view: {...this.view}, moved: false, id: e.pointerId};
      if (key) this.cb.onMarkerDown?.(key);
    });
    el.addEventListener('pointermove', (e) => {
      if (!press || e.pointerId !== press.id) return;
      const dx = e.clientX - press.x, dy = e.clientY - press.y;
      if (Math.hypot(dx, dy) >= CLICK_SLOP_PX) press.moved = true;
      if (!press.moved) return;
      if (press.key) {
        const p = this.toImage(e.clientX, e.clientY);
        if (this.image) {
          p[0] = Math.min(this.image.width, Math.max(0, p[0]));
          p[1] = Math.min(this.image.height, Math.max(0, p[1]));
        }
        this.cb.onMarkerDrag?.(press.key, p);
      } else {
        this.view = {...this.view, x: press.view.x + dx, y: press.view.y + dy};
        this.requestDraw();
      }
    });
    const end = (e) => {
      if (!press || e.pointerId !== press.id) return;
      const p = press;
      press = null;
      if (p.key) {
        this.cb.onMarkerUp?.(p.key);
        return;
      }
      if (!p.moved && e.type === 'pointerup' && e.button === 0 && this.interactive) {
        const q = this.toImage(e.clientX, e.clientY);
        if (this.inside(q)) this.cb.onPick?.(q);
      }
    };
    el.addEventListener('pointerup', end);
    el.addEventListener('pointercancel', end);
    el.addEventListener('wheel', (e) => {
      e.preventDefault();
      if (!this.image) return;
      const r = el.getBoundingClientRect();
      const px = e.clientX - r.left, py = e.clientY - r.top;
      const factor = Math.exp(-e.deltaY * 0.0015);
      const scale = Math.min(64, Math.max(0.02, this.view.scale * factor));
      const k = scale / this.view.scale;
      this.view = {scale, x: px - (px - this.view.x) * k, y: py - (py - this.view.y) * k};
      this.requestDraw();
    }, {passive: false});
    el.addEventListener('dblclick', () => this.fit());
  }
}
