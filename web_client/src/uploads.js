// Files in and out: a photo adds a sticker (Add photo…, or dropped on the page), an image becomes
// the selected sticker's silhouette mask, a model file becomes a new session (New model…, or
// dropped; `?async=1`: the build's progress comes over the WebSocket), and the exports (GLB, atlas
// PNG). Owns the file inputs, their buttons and the page's drag and drop.
import {edits} from './protocol.js';
import {Rest} from './rest.js';

const $ = (id) => document.getElementById(id);
export const MODEL_EXTENSIONS = ['obj', 'ply', 'off', 'gltf', 'glb', 'drc'];
const MAX_NAME_BYTES = 200;

/// The lower-case extension of a file name ('' for none).
export function extensionOf(name) {
  const dot = name.lastIndexOf('.');
  return dot < 0 ? '' : name.slice(dot + 1).toLowerCase();
}

/// A file name cut to the protocol's 200 UTF-8 bytes without splitting a character.
export function stickerName(fileName) {
  return new TextDecoder().decode(new TextEncoder().encode(fileName).slice(0, MAX_NAME_BYTES)).replace(/\uFFFD$/, '');
}

export class Uploads {
  /// `session`: session.js's SessionLink (a new model opens its session); `sync`: edit_sync.js.
  constructor(editor, {rest, sync, session}) {
    this.editor = editor;
    this.rest = rest;
    this.sync = sync;
    this.session = session;
    this.dragDepth = 0;  // dragenter minus dragleave: the page is highlighted while > 0
    this.install();
  }

  install() {
    const picker = (button, input, fn) => {
      $(button).onclick = () => $(input).click();
      $(input).onchange = (e) => {
        const f = e.target.files[0];
        e.target.value = '';
        if (f) fn(f);
      };
    };
    picker('new-model', 'model-file', (f) => this.newSessionFromFile(f));
    picker('add-sticker', 'sticker-file', (f) => this.addStickerFromFile(f));
    picker('opt-mask', 'mask-file', (f) => this.setMaskFromFile(f));
    const id = () => this.editor.sessionId;
    $('export-glb').onclick = () => id() && this.rest.download(`/v1/sessions/${id()}/model.glb`, 'flexistickers.glb');
    $('export-png').onclick = () => id() && this.rest.download(`/v1/sessions/${id()}/atlas?format=png`, 'flexistickers_atlas.png');

    // Drag and drop: a photo adds a sticker, a model file starts a session.
    window.addEventListener('dragenter', (e) => {
      e.preventDefault();
      this.dragDepth++;
      document.body.classList.add('drag-over');
    });
    window.addEventListener('dragleave', () => {
      if (--this.dragDepth <= 0) (this.dragDepth = 0), document.body.classList.remove('drag-over');
    });
    window.addEventListener('dragover', (e) => e.preventDefault());
    window.addEventListener('drop', (e) => {
      e.preventDefault();
      this.dragDepth = 0;
      document.body.classList.remove('drag-over');
      const file = e.dataTransfer?.files?.[0];
      if (file) this.openDroppedFile(file);
    });
  }

  openDroppedFile(file) {
    if (MODEL_EXTENSIONS.includes(extensionOf(file.name))) return this.newSessionFromFile(file);
    return this.addStickerFromFile(file);
  }

  /// Uploads an image to the session's assets: the 201 answer, or null after a toast `what: why`.
  async uploadImage(file, what) {
    const bar = $('upload-progress');
    let res;
    try {
      res = await this.rest.upload(`/v1/sessions/${this.editor.sessionId}/images`, file, (f) => {
        bar.hidden = false;
        bar.value = f;
      });
    } catch (e) {
      this.editor.toast(`${what}: ${e.message}`);
      return null;
    } finally {
      bar.hidden = true;
    }
    if (res.status === 201) return res;
    this.editor.toast(`${what}: ${file.name}: ${Rest.problemText(res)}`);
    return null;
  }

  async addStickerFromFile(file) {
    const e = this.editor;
    if (!e.sessionId || !e.state) return e.toast('Open a session first.');
    if (file.type && !file.type.startsWith('image/')) return e.toast(`${file.name} is not an image (${file.type}).`);
    const res = await this.uploadImage(file, 'Photo not added');
    if (!res) return;
    const ack = await this.sync.sendOrToast(edits.addSticker(res.body.image, {name: stickerName(file.name)}), 'Sticker not added');
    if (ack) e.selectWhenPresent(ack.created);
  }

  /// A silhouette mask for the selected sticker: uploaded like a photo, then update_sticker.
  async setMaskFromFile(file) {
    const e = this.editor;
    const s = e.currentSticker();
    if (!s) return;
    const res = await this.uploadImage(file, 'Mask not set');
    if (!res) return;
    const photo = await this.rest.photo(s.image).catch(() => null);
    if (photo && (photo.width !== res.body.width || photo.height !== res.body.height))
      return e.toast(`Mask not set: ${file.name} is ${res.body.width}×${res.body.height}, the photo ${photo.width}×${photo.height}.`);
    this.sync.sendOrToast(edits.updateSticker(s.id, {mask: res.body.image}), 'Mask not set');
  }

  async newSessionFromFile(file) {
    const e = this.editor;
    const ext = extensionOf(file.name);
    const format = MODEL_EXTENSIONS.includes(ext) ? `&format=${ext}` : '';
    const text = `Uploading ${file.name}…`;
    let res;
    try {
      res = await this.rest.upload(`/v1/sessions?async=1${format}`, file, (f) => e.setProgress(text, f), {'X-Filename': file.name});
    } catch (err) {
      e.setProgress(null);
      return e.toast(`Model not uploaded: ${err.message}`);
    }
    if (res.status !== 202 && res.status !== 201) {
      e.setProgress(null);
      return e.toast(`Model not accepted: ${file.name}: ${Rest.problemText(res)}`);
    }
    this.session.open(res.body.id);
    e.setProgress('Building the session…', 0);
  }
}
