// The two views bound to the editor, and the sidebar's View section: the model shaded with the
// atlas frame on screen, the F heat map or plain; the photo pane showing the selected sticker's
// photo (or the atlas on the Atlas tab) with the mapping overlay; the Fit buttons. The markers are
// markers.js's, the mapping comes from mapping.js.
const $ = (id) => document.getElementById(id);

export class Views {
  constructor(editor, {rest, model, image}) {
    this.editor = editor;
    this.rest = rest;
    this.model = model;
    this.image = image;
    this.shownPhoto = null;  // the asset of the photo shown (or loading) in the photo pane
    const s = editor.signals;
    s.sessionChanged.add(() => (this.shownPhoto = null));
    s.stateChanged.add(() => this.showSelectedPhoto());
    s.selectionChanged.add(({sticker}) => sticker && this.showSelectedPhoto());
    s.meshLoaded.add(() => this.onMeshLoaded());
    s.frameShown.add((frame) => this.onFrameShown(frame));
    s.mappingChanged.add(() => this.showMapping());
    s.viewChanged.add((changed) => this.onViewChanged(changed));
    this.install();
  }

  install() {
    const e = this.editor;
    $('fit-model').onclick = () => this.model.fit();
    $('fit-image').onclick = () => this.image.fit();
    for (const r of document.querySelectorAll('input[name="shading"]')) r.onchange = () => e.setView({shading: r.value});
    for (const r of document.querySelectorAll('input[name="image-tab"]')) r.onchange = () => e.setView({imageTab: r.value});
    $('show-wire').onchange = (ev) => e.setView({showWire: ev.target.checked});
    $('show-markers').onchange = (ev) => e.setView({showMarkers: ev.target.checked});
  }

  /// F: both views fitted.
  fitBoth() {
    this.model.fit();
    this.image.fit();
  }

  onMeshLoaded() {
    const e = this.editor;
    const sticker = e.currentSticker();
    this.model.fit(sticker ? sticker.constraints.map((c) => this.model.pointPosition(c.mesh)).filter(Boolean) : null);
    if (e.atlasImage) this.model.setAtlas(e.atlasImage, {preview: e.atlasPreview});
    this.model.setShading(e.shading);
  }

  onFrameShown(frame) {
    const e = this.editor;
    this.model.setAtlas(e.atlasImage, {preview: frame.preview});
    if (e.imageTab === 'atlas') this.image.setImage(e.atlasImage, {keepView: true});
  }

  onViewChanged(changed) {
    const e = this.editor;
    // The controls follow the options (changed by keys too).
    for (const r of document.querySelectorAll('input[name="shading"]')) r.checked = r.value === e.shading;
    for (const r of document.querySelectorAll('input[name="image-tab"]')) r.checked = r.value === e.imageTab;
    $('show-wire').checked = e.showWire;
    $('show-markers').checked = e.showMarkers;
    if (changed.includes('shading')) {
      this.model.setShading(e.shading);
      if (e.shading === 'heat') this.showMapping();
    }
    if (changed.includes('showWire') || changed.includes('imageTab')) this.image.setShowWire(e.showWire && e.imageTab === 'photo');
    if (changed.includes('imageTab')) {
      this.image.setInteractive(e.imageTab === 'photo');
      if (e.imageTab === 'atlas') {
        this.shownPhoto = null;
        this.image.setImage(e.atlasImage);
        this.image.setPlaceholder('No atlas frame yet.');
      } else {
        this.showSelectedPhoto();
      }
    }
  }

  /// The photo pane on the Photo tab: the selected sticker's photo (loaded once per session).
  showSelectedPhoto() {
    const e = this.editor;
    if (e.imageTab !== 'photo') return;
    const sticker = e.currentSticker();
    if (!sticker) {
      this.shownPhoto = null;
      this.image.setImage(null);
      this.image.setPlaceholder(e.state ? 'No sticker yet: add a photo (Add photo…, or drop one here).' : 'Connecting…');
      return;
    }
    if (this.shownPhoto === sticker.image) return;
    this.shownPhoto = sticker.image;
    this.image.setImage(null);
    this.image.setPlaceholder('Loading the photo…');
    this.rest.photo(sticker.image).then(
      (bitmap) => {
        if (this.shownPhoto === sticker.image && e.imageTab === 'photo') this.image.setImage(bitmap);
      },
      (err) => {
        this.shownPhoto = null;
        this.image.setPlaceholder(`Cannot show the photo: ${err.message}`);
      });
  }

  /// The mapping on screen: the overlay's mesh mapped by T, the heat map's F (grey without one).
  showMapping() {
    const e = this.editor;
    const m = e.mapping;
    this.image.setWire(m ? {vertices: m.vertices, faces: e.meshFaces} : null);
    if (e.shading === 'heat') {
      if (m) this.model.setHeat(m.distanceSum);
      else this.model.setHeat(new Array(this.model.numServerVertices ?? 0).fill(null));
    }
  }
}
