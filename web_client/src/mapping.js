// The selected sticker's mapping (T per vertex and F, the `get_mapping` reply), asked for only
// while something shows it (the F heat map or the mapping overlay) and the mesh is loaded: one
// request at a time, another one after it when the state moved on meanwhile, an older reply never
// over a newer one (editor.mappingGate). No DOM: runs in node too (tests/web_client/mapping.test.mjs).

export class MappingSync {
  constructor(editor) {
    this.editor = editor;
    this.inflight = false;  // a get_mapping is on its way
    this.again = false;     // ask again when it is back
    const s = editor.signals;
    const refresh = () => this.refresh();
    for (const signal of [s.stateChanged, s.selectionChanged, s.meshLoaded]) signal.add(refresh);
    s.viewChanged.add((changed) => {
      if (changed.includes('shading') || changed.includes('showWire')) refresh();
    });
    s.sessionChanged.add(() => {
      this.inflight = false;
      this.again = false;
    });
  }

  needed() {
    const e = this.editor;
    return (e.showWire || e.shading === 'heat') && e.currentSticker() && e.meshFaces;
  }

  refresh() {
    const e = this.editor;
    if (!this.needed() || !e.conn) return;
    if (this.inflight) {
      this.again = true;
      return;
    }
    const sticker = e.selectedSticker;
    if (e.mapping && e.mapping.sticker === sticker && e.mapping.revision >= e.stateGate.revision) return;
    this.inflight = true;
    e.conn.request({op: 'get_mapping', sticker}).then(
      (m) => {
        if (m.sticker !== e.selectedSticker || !e.mappingGate.offer(m.revision)) return;
        e.setMapping(m);
      },
      (err) => {
        if (err.status === 409 || err.status === 404) e.setMapping(null);
      }).finally(() => {
      this.inflight = false;
      if (this.again) {
        this.again = false;
        this.refresh();
      }
    });
  }
}
