// The header's status line (connection, "recomputing…" / "up to date" / "offline: edits wait",
// the last edit-to-frame latency, the revision shown), the header buttons that need a session,
// the banner, the model pane's progress and the toasts.
const $ = (id) => document.getElementById(id);
const SESSION_BUTTONS = ['undo', 'redo', 'export-glb', 'export-png', 'share', 'add-sticker'];
const TOASTS_KEPT = 4;

/// The work text of the status line.
export function workText(editor, connected) {
  if (!editor.state) return '';
  if (!connected) return 'offline: edits wait';
  return editor.busy() ? 'recomputing…' : 'up to date';
}

export class StatusBar {
  constructor(editor) {
    this.editor = editor;
    const s = editor.signals;
    const refresh = () => this.refresh();
    for (const signal of [s.sessionChanged, s.stateChanged, s.overridesChanged, s.editAcknowledged, s.frameShown, s.connectionChanged]) signal.add(refresh);
    s.connectionChanged.add(({state, text}) => {
      $('status').dataset.state = state;
      $('status-text').textContent = text;
    });
    s.bannerChanged.add((text) => {
      const b = $('banner');
      b.hidden = !text;
      b.textContent = text ?? '';
    });
    s.progressChanged.add((p) => {
      $('model-progress').hidden = !p;
      if (!p) return;
      $('model-progress-text').textContent = `${p.text}${p.fraction > 0 ? ` ${Math.round(p.fraction * 100)}%` : ''}`;
      $('model-progress-bar').value = p.fraction;
    });
    s.toast.add((text, kind) => this.toast(text, kind));
  }

  refresh() {
    const e = this.editor;
    const connected = e.conn?.connected ?? false;
    for (const id of SESSION_BUTTONS) $(id).disabled = !e.sessionId || !e.state;
    const work = $('status-work');
    work.dataset.busy = String(e.busy());
    work.textContent = workText(e, connected);
    $('status-latency').textContent = e.stats.lastLatencyMs !== null ? `frame ${e.stats.lastLatencyMs} ms` : '';
    $('status-revision').textContent = e.state ? `rev ${e.stateGate.revision}` : '';
  }

  toast(text, kind = 'error') {
    const el = document.createElement('div');
    el.className = `toast ${kind}`;
    el.setAttribute('role', kind === 'error' ? 'alert' : 'status');
    el.dataset.testid = 'toast';
    el.textContent = text;
    const toasts = $('toasts');
    toasts.appendChild(el);
    while (toasts.children.length > TOASTS_KEPT) toasts.firstChild.remove();
    setTimeout(() => el.remove(), kind === 'error' ? 9000 : 5000);
  }
}
