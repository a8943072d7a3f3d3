// The selected sticker's constraint list (pair i numbered and coloured as its markers; its mesh
// end and photo point, local drags applied; a pair whose leave-one-out residual stands out is
// flagged ⚠; ✕ deletes), the count, and the hint under it (what to click next, how many more pairs
// the mode needs, why the sticker is not painted).
import {edits, outlierConstraints} from './protocol.js';
import {pairColor} from './colors.js';

const $ = (id) => document.getElementById(id);

/// The hint under the constraint list. `need`: the fewest pairs the sticker's mode takes
/// (editor.minConstraints); `problem`: why the last frame did not paint it, or undefined.
export function placeHint({pending, count, need, problem}) {
  let hint;
  if (pending?.mesh && !pending.image) hint = 'Now click the same point on the photo (Esc cancels).';
  else if (pending?.image && !pending.mesh) hint = 'Now click the same point on the model (Esc cancels).';
  else if (count < need) hint = `Click a point on the model, then the same point on the photo. ${need - count} more pair(s) needed for a mapping.`;
  else hint = 'Drag a numbered point to adjust; click the model or photo to add a pair.';
  return problem ? `${hint} Not painted: ${problem}.` : hint;
}

export class ConstraintPanel {
  constructor(editor, {sync}) {
    this.editor = editor;
    this.sync = sync;
    this.listSignature = null;  // what the list shows now: rebuilt only when that changes
    const s = editor.signals;
    const refresh = () => this.refresh();
    for (const signal of [s.sessionChanged, s.stateChanged, s.selectionChanged, s.overridesChanged, s.frameShown]) signal.add(refresh);
  }

  refresh() {
    const e = this.editor;
    const s = e.currentSticker();
    if (!s) return;  // the whole options section is hidden (sticker_panel.js)
    const constraints = e.constraintsOf(s);
    $('constraint-count').textContent = `(${constraints.length})`;
    const info = e.mappingInfo.get(s.id);
    const signature = JSON.stringify([s.id, e.selectedConstraint, constraints, info?.residuals ?? null]);
    if (signature !== this.listSignature) this.renderList(s, constraints);
    this.listSignature = signature;
    $('place-hint').textContent = placeHint({pending: e.pending, count: constraints.length, need: e.minConstraints(s.mode), problem: e.unpainted.get(s.id)});
  }

  renderList(s, constraints) {
    const e = this.editor;
    const residuals = e.mappingInfo.get(s.id)?.residuals ?? {};
    const flagged = outlierConstraints(residuals);
    $('constraint-list').replaceChildren(...constraints.map((c, i) => {
      const li = document.createElement('li');
      li.dataset.constraint = c.id;
      if (c.id === e.selectedConstraint) li.classList.add('selected');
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
      del.onclick = (ev) => {
        ev.stopPropagation();
        this.sync.sendOrToast(edits.deleteConstraint(s.id, c.id), 'Delete refused');
      };
      li.append(sw, where, del);
      li.onclick = () => e.selectConstraint(c.id);
      return li;
    }));
  }
}
