// Unit tests of the keyboard shortcuts (web_client/src/shortcuts.js shortcutOf): what each key
// does, that only Esc acts while typing, that modifiers are not confused with plain keys, and
// that the help dialog (index.html) lists them. Run: node --test tests/web_client/.
import {test, describe} from 'node:test';
import assert from 'node:assert/strict';
import {readFileSync} from 'node:fs';
import {dirname, join} from 'node:path';
import {fileURLToPath} from 'node:url';

import {shortcutOf} from '../../web_client/src/shortcuts.js';

const action = (event, context) => shortcutOf(event, context)?.action ?? null;

describe('shortcutOf', () => {
  test('undo and redo: Ctrl/Cmd+Z, Ctrl+Shift+Z, Ctrl+Y (the browser\'s own handling prevented)', () => {
    assert.deepEqual(shortcutOf({key: 'z', ctrlKey: true}), {action: 'undo', preventDefault: true});
    assert.equal(action({key: 'z', metaKey: true}), 'undo');
    assert.equal(action({key: 'Z', ctrlKey: true, shiftKey: true}), 'redo');
    assert.equal(action({key: 'y', ctrlKey: true}), 'redo');
    assert.equal(action({key: 'z'}), null, 'a plain z does nothing');
  });

  test('Delete and Backspace delete; Esc cancels, even while typing', () => {
    assert.deepEqual(shortcutOf({key: 'Delete'}), {action: 'delete', preventDefault: true});
    assert.equal(action({key: 'Backspace'}), 'delete');
    assert.equal(action({key: 'Escape'}), 'cancel');
    assert.equal(action({key: 'Escape'}, {typing: true}), 'cancel');
  });

  test('while typing in a field nothing else is a shortcut', () => {
    for (const event of [{key: 'Delete'}, {key: 'z', ctrlKey: true}, {key: 'f'}, {key: 'ArrowLeft'}, {key: '?'}])
      assert.equal(action(event, {typing: true, pairSelected: true}), null, event.key);
  });

  test('arrows nudge the selected pair by 1 px, with Shift by 10; without a selection they do nothing', () => {
    assert.deepEqual(shortcutOf({key: 'ArrowLeft'}, {pairSelected: true}), {action: 'nudge', args: [-1, 0], preventDefault: true});
    assert.deepEqual(shortcutOf({key: 'ArrowRight'}, {pairSelected: true}).args, [1, 0]);
    assert.deepEqual(shortcutOf({key: 'ArrowUp', shiftKey: true}, {pairSelected: true}).args, [0, -10]);
    assert.deepEqual(shortcutOf({key: 'ArrowDown', shiftKey: true}, {pairSelected: true}).args, [0, 10]);
    assert.equal(action({key: 'ArrowDown'}), null);
    assert.equal(action({key: 'ArrowDown', altKey: true}, {pairSelected: true}), null);
  });

  test('F fits, H heat map, M overlay, A photo/atlas, ? help; not with Ctrl or Alt', () => {
    assert.equal(action({key: 'f'}), 'fit');
    assert.equal(action({key: 'F', shiftKey: true}), 'fit');
    assert.equal(action({key: 'h'}), 'toggleHeat');
    assert.equal(action({key: 'm'}), 'toggleWire');
    assert.equal(action({key: 'a'}), 'toggleTab');
    assert.equal(action({key: '?', shiftKey: true}), 'help');
    assert.equal(action({key: 'f', ctrlKey: true}), null);
    assert.equal(action({key: 'h', altKey: true}), null);
    assert.equal(action({key: 'q'}), null);
  });

  test('the help dialog lists every shortcut', () => {
    const html = readFileSync(join(dirname(fileURLToPath(import.meta.url)), '..', '..', 'web_client', 'index.html'), 'utf8');
    const help = html.slice(html.indexOf('<dialog id="help">'), html.indexOf('</dialog>'));
    for (const k of ['<kbd>Delete</kbd>', '<kbd>Backspace</kbd>', '<kbd>Esc</kbd>', 'Arrow keys', '<kbd>Z</kbd>', '<kbd>Y</kbd>', '<kbd>F</kbd>', '<kbd>H</kbd>', '<kbd>M</kbd>', '<kbd>A</kbd>', '<kbd>?</kbd>'])
      assert.ok(help.includes(k), `help lists ${k}`);
  });
});
