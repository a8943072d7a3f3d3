// The sidebar's sticker list (paint order, the top one painted last: ↑ / ↓ reorder, ✎ or a
// double-click renames, ✕ deletes, ⚠ marks one the server could not paint) and the selected
// sticker's options (name, mapping mode and the mode auto chose, D-Buffer, culling, mask).
import {DEFAULT_MODE, MODES, edits} from './protocol.js';

const $ = (id) => document.getElementById(id);

/// What the list shows, as a string: the list is rebuilt only when it changes, since a rebuild
/// between a button's press and release would swallow the click (frames come many times a
/// second during drags).
export function stickerListSignature(editor) {
  const stickers = editor.state?.stickers ?? [];
  return JSON.stringify([editor.selectedSticker, [...editor.unpainted], stickers.map((s) => [s.id, s.name, s.mode, s.constraints.length])]);
}

export class StickerPanel {
  constructor(editor, {sync}) {
    this.editor = editor;
    this.sync = sync;
    this.listSignature = null;  // what the list shows now (stickerListSignature)
    const s = editor.signals;
    const refresh = () => this.refresh();
    for (const signal of [s.sessionChanged, s.stateChanged, s.selectionChanged, s.frameShown]) signal.add(refresh);
    this.install();
  }

  install() {
    const option = (id, field, read) => {
      $(id).onchange = () => {
        const s = this.editor.currentSticker();
        if (!s) return;
        this.sync.sendOrToast(edits.updateSticker(s.id, {[field]: read($(id))}), 'Option not changed');
      };
    };
    option('opt-name', 'name', (el) => el.value);
    option('opt-mode', 'mode', (el) => el.value);
    option('opt-dbuffer', 'dbuffer', (el) => el.checked);
    option('opt-cull', 'local_cull', (el) => el.checked);
    option('opt-cull-cos', 'cull_cos', (el) => Number(el.value));
    $('opt-mask-clear').onclick = () => {
      const s = this.editor.currentSticker();
      if (s?.mask) this.sync.sendOrToast(edits.updateSticker(s.id, {mask: null}), 'Mask not cleared');
    };
  }

  refresh() {
    this.renderList();
    this.renderOptions();
  }

  renderList() {
    const e = this.editor;
    const signature = stickerListSignature(e);
    if (signature === this.listSignature) return;
    this.listSignature = signature;
    const stickers = e.state?.stickers ?? [];
    const items = stickers.map((s, i) => {
      const li = document.createElement('li');
      li.dataset.sticker = s.id;
      if (s.id === e.selectedSticker) li.classList.add('selected');
      const name = document.createElement('span');
      name.className = 'name';
      name.textContent = `${s.name || s.id}`;
      const problem = e.unpainted.get(s.id);
      name.title = problem ? `not painted: ${problem}` : `${s.id}: ${s.constraints.length} constraints, ${s.mode}; paint order ${i + 1} (later ones on top)`;
      if (problem) name.textContent += ' ⚠';
      li.append(name);
      const button = (label, title, fn, disabled = false) => {
        const b = document.createElement('button');
        b.textContent = label;
        b.title = title;
        b.disabled = disabled;
        b.onclick = (ev) => {
          ev.stopPropagation();
          fn();
        };
        li.append(b);
      };
      button('↑', 'Paint later (on top)', () => this.sync.sendOrToast(edits.moveSticker(s.id, i + 1), 'Not moved'), i === stickers.length - 1);
      button('↓', 'Paint earlier (below)', () => this.sync.sendOrToast(edits.moveSticker(s.id, i - 1), 'Not moved'), i === 0);
      button('✎', 'Rename', () => this.rename(s));
      button('✕', 'Delete this sticker', () => {
        if (confirm(`Delete the sticker "${s.name || s.id}" and its ${s.constraints.length} constraints? (Undo brings it back.)`))
          this.sync.sendOrToast(edits.removeSticker(s.id), 'Not deleted');
      });
      li.onclick = () => e.selectSticker(s.id);
      li.ondblclick = () => this.rename(s);
      return li;
    });
    // Top of the list = painted last = on top.
    $('sticker-list').replaceChildren(...items.reverse());
  }

  rename(s) {
    const name = prompt('Sticker name', s.name);
    if (name === null || name === s.name) return;
    this.sync.sendOrToast(edits.updateSticker(s.id, {name}), 'Not renamed');
  }

  /// The selected sticker's options; a field being edited is left alone.
  renderOptions() {
    const e = this.editor;
    const s = e.currentSticker();
    $('sticker-options').hidden = !s;
    if (!s) return;
    const set = (id, fn) => {
      if (document.activeElement !== $(id)) fn($(id));
    };
    set('opt-name', (el) => (el.value = s.name));
    set('opt-mode', (el) => (el.value = MODES.includes(s.mode) ? s.mode : DEFAULT_MODE));
    const used = e.mappingInfo.get(s.id)?.mode;
    $('opt-mode-used').textContent = used && used !== s.mode ? `using ${used}` : '';
    set('opt-dbuffer', (el) => (el.checked = s.dbuffer));
    set('opt-cull', (el) => (el.checked = s.local_cull));
    set('opt-cull-cos', (el) => (el.value = s.cull_cos));
    $('opt-cull-cos').disabled = !s.local_cull;
    $('opt-mask-state').textContent = s.mask ? 'set' : 'none';
    $('opt-mask-clear').disabled = !s.mask;
  }
}
