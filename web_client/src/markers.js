// The constraint markers, shared by both views: which markers there are (pair i is marker i + 1 in
// the same colour on the model and on the photo; the pair being placed; the selected and the
// flagged ones), how one is drawn on a 2D canvas, and how a press finds the nearest. No three.js
// here: the 2D image view imports this, and it runs in node (tests/web_client/markers.test.mjs).
import {outlierConstraints} from './protocol.js';
import {pairColor} from './colors.js';

/// The key of the pair being placed (never dragged, never picked).
export const PENDING_KEY = '__pending';
export const MARKER_RADIUS_PX = 8;
/// A press this close to a marker's centre (CSS pixels) picks it.
export const MARKER_HIT_PX = MARKER_RADIUS_PX + 4;

/// The markers of the selected sticker, local drags applied: [{key, label, color, point (mesh
/// end), image ([x, y]), selected, flagged, pending?}]; none when markers are hidden, but the pair
/// being placed is always shown.
export function buildMarkers(editor) {
  const sticker = editor.currentSticker();
  const markers = [];
  if (sticker && editor.showMarkers) {
    const flagged = outlierConstraints(editor.mappingInfo.get(sticker.id)?.residuals);
    editor.constraintsOf(sticker).forEach((c, i) => {
      markers.push({key: c.id, label: String(i + 1), color: pairColor(i), point: c.mesh, image: c.image,
                    selected: c.id === editor.selectedConstraint, flagged: flagged.has(c.id)});
    });
  }
  if (sticker && editor.pending) {
    const i = sticker.constraints.length;
    markers.push({key: PENDING_KEY, label: String(i + 1), color: pairColor(i), point: editor.pending.mesh, image: editor.pending.image,
                  selected: true, pending: true});
  }
  return markers;
}

/// Keeps both views' markers equal to buildMarkers(editor); the photo view shows them only on
/// the photo tab (the atlas has no constraint points).
export function bindMarkers(editor, model, image) {
  const refresh = () => {
    const markers = buildMarkers(editor);
    model.setMarkers(markers);
    image.setMarkers(editor.imageTab === 'photo' ? markers : []);
  };
  const s = editor.signals;
  for (const signal of [s.sessionChanged, s.stateChanged, s.selectionChanged, s.overridesChanged, s.frameShown, s.meshLoaded]) signal.add(refresh);
  s.viewChanged.add((changed) => {
    if (changed.includes('imageTab') || changed.includes('showMarkers')) refresh();
  });
  return refresh;
}

/// The key of the candidate ({key, x, y}) nearest to (x, y) within MARKER_HIT_PX, or null.
export function nearestMarker(candidates, x, y) {
  let best = null, bestD = MARKER_HIT_PX;
  for (const m of candidates) {
    const d = Math.hypot(m.x - x, m.y - y);
    if (d < bestD) (best = m.key), (bestD = d);
  }
  return best;
}

/// Draws a marker centred at (x, y) on a 2D context: a disc in its colour with its label, a white
/// ring when selected, dashed when being placed, a red ring when flagged as a likely mis-click.
export function drawMarker(ctx, x, y, m, alpha = 1) {
  ctx.save();
  ctx.globalAlpha = alpha;
  ctx.beginPath();
  ctx.arc(x, y, MARKER_RADIUS_PX + (m.selected ? 3 : 0), 0, Math.PI * 2);
  ctx.fillStyle = m.color;
  ctx.fill();
  ctx.lineWidth = m.selected ? 3 : 1.5;
  ctx.strokeStyle = m.selected ? '#ffffff' : 'rgba(0,0,0,0.8)';
  if (m.pending) ctx.setLineDash([3, 2]);
  ctx.stroke();
  ctx.setLineDash([]);
  if (m.flagged) {
    // A pair whose residual is far above the others' (protocol.js outlierConstraints): a red ring.
    ctx.beginPath();
    ctx.arc(x, y, MARKER_RADIUS_PX + (m.selected ? 3 : 0) + 4, 0, Math.PI * 2);
    ctx.lineWidth = 2.5;
    ctx.strokeStyle = '#ff2a2a';
    ctx.stroke();
  }
  ctx.fillStyle = '#000';
  ctx.font = 'bold 10px system-ui, sans-serif';
  ctx.textAlign = 'center';
  ctx.textBaseline = 'middle';
  ctx.fillText(m.label, x, y + 0.5);
  ctx.restore();
}
