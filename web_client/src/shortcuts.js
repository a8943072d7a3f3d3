// The keyboard shortcuts (the help dialog, index.html, lists them): which key does what is a
// table-like pure function, shortcutOf (tested in node: tests/web_client/shortcuts.test.mjs);
// installShortcuts runs the action it names.

const NUDGE = {ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, -1], ArrowDown: [0, 1]};
const PLAIN_KEYS = {f: 'fit', h: 'toggleHeat', m: 'toggleWire', a: 'toggleTab'};

/// The action of a keydown: {action, args?, preventDefault?} or null. `key`, `ctrlKey`, `metaKey`,
/// `shiftKey`, `altKey`: the event's; `typing`: the focus is in a text field, a select or a text
/// area (only Esc acts there); `pairSelected`: a constraint pair is selected (arrows nudge it).
export function shortcutOf({key, ctrlKey = false, metaKey = false, shiftKey = false, altKey = false}, {typing = false, pairSelected = false} = {}) {
  if (key === 'Escape') return {action: 'cancel'};
  if (typing) return null;
  const mod = ctrlKey || metaKey;
  const k = key.toLowerCase();
  if (mod && k === 'z') return {action: shiftKey ? 'redo' : 'undo', preventDefault: true};
  if (mod && k === 'y') return {action: 'redo', preventDefault: true};
  if (mod || altKey) return null;
  if (key === 'Delete' || key === 'Backspace') return {action: 'delete', preventDefault: true};
  if (NUDGE[key] && pairSelected) {
    const step = shiftKey ? 10 : 1;
    return {action: 'nudge', args: NUDGE[key].map((d) => d * step), preventDefault: true};
  }
  if (PLAIN_KEYS[k]) return {action: PLAIN_KEYS[k]};
  if (key === '?') return {action: 'help'};
  return null;
}

/// Runs `actions[name](...args)` for the shortcut of every keydown on the window.
export function installShortcuts(editor, actions) {
  window.addEventListener('keydown', (e) => {
    const t = e.target;
    const typing = t instanceof HTMLInputElement || t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement;
    const shortcut = shortcutOf(e, {typing, pairSelected: !!editor.selectedConstraint});
    if (!shortcut) return;
    if (shortcut.preventDefault) e.preventDefault();
    actions[shortcut.action](...(shortcut.args ?? []));
  });
}
