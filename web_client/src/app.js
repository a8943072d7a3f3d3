// The sticker editor's composition root: the editor state (editor.js), the two views, and one
// module per concern, wired through the editor's signals (web_client/README.md, "Modules"). The
// server owns the session: local drags are shown at once and reconciled with its state by revision.
import {facePoint} from './protocol.js';
import {Editor} from './editor.js';
import {Rest} from './rest.js';
import {EditSync} from './edit_sync.js';
import {SessionLink} from './session.js';
import {MappingSync} from './mapping.js';
import {ModelView} from './model_view.js';
import {ImageView} from './image_view.js';
import {bindMarkers} from './markers.js';
import {Views} from './views.js';
import {Uploads} from './uploads.js';
import {StickerPanel} from './sticker_panel.js';
import {ConstraintPanel} from './constraint_panel.js';
import {StatusBar} from './status_bar.js';
import {installShortcuts} from './shortcuts.js';

const $ = (id) => document.getElementById(id);

const editor = new Editor({token: new URLSearchParams(location.search).get('token') || ''});
const rest = new Rest(editor);
const sync = new EditSync(editor);

// A press on a marker starts a gesture; its drag moves that end; a click elsewhere places one.
const model = new ModelView($('model-view'), {
  onPick: (hit) => sync.placeMeshEnd(facePoint(hit.face, hit.bary)),
  onMarkerDown: (key) => sync.startGesture(key),
  onMarkerDrag: (key, hit) => sync.dragEnd(key, {mesh: facePoint(hit.face, hit.bary)}),
  onMarkerUp: () => {},
});
const image = new ImageView($('image-view'), {
  onPick: (q) => sync.placeImageEnd(q),
  onMarkerDown: (key) => sync.startGesture(key),
  onMarkerDrag: (key, q) => sync.dragEnd(key, {image: q}),
  onMarkerUp: () => {},
});
editor.model = model;
editor.image = image;

const session = new SessionLink(editor, {rest, model, image});
new MappingSync(editor);
const views = new Views(editor, {rest, model, image});
bindMarkers(editor, model, image);
new StatusBar(editor);
new StickerPanel(editor, {sync});
new ConstraintPanel(editor, {sync});
new Uploads(editor, {rest, sync, session});

$('undo').onclick = () => sync.undo();
$('redo').onclick = () => sync.redo();
$('help-button').onclick = () => $('help').showModal();
installShortcuts(editor, {
  cancel: () => editor.cancelPending(),
  undo: () => sync.undo(),
  redo: () => sync.redo(),
  delete: () => sync.deleteSelected(),
  nudge: (dx, dy) => sync.nudge(dx, dy),
  fit: () => views.fitBoth(),
  toggleHeat: () => editor.setView({shading: editor.shading === 'heat' ? 'texture' : 'heat'}),
  toggleWire: () => editor.setView({showWire: !editor.showWire}),
  toggleTab: () => editor.setView({imageTab: editor.imageTab === 'atlas' ? 'photo' : 'atlas'}),
  help: () => $('help').showModal(),
});

window.flexi = editor;  // for the console and the browser tests (README "Test hooks")
session.start();
