// The 3D view: the session's mesh (from the WebSocket mesh frame, a Draco GLB) with the live atlas
// as its texture or the F heat map as vertex colours, orbit/zoom/pan, raycast picking that returns
// the server's (face, barycentric) and constraint markers drawn on a 2D overlay. Renders only when
// something changed (requestRender), never in a loop.
import * as THREE from 'three';
import {OrbitControls} from 'three/addons/controls/OrbitControls.js';
import {GLTFLoader} from 'three/addons/loaders/GLTFLoader.js';
import {DRACOLoader} from 'three/addons/loaders/DRACOLoader.js';
import {acceleratedRaycast, computeBoundsTree, disposeBoundsTree} from 'three-mesh-bvh';
import {heatColor} from './colors.js';
import {drawMarker, nearestMarker} from './markers.js';

const CLICK_SLOP_PX = 4;  // a press that moves less than this is a click, not an orbit

export class ModelView {
  /// `container` holds the WebGL canvas and the marker overlay. Callbacks:
  ///  onPick({face, bary})            a click on the mesh (not on a marker)
  ///  onMarkerDown(key), onMarkerDrag(key, {face, bary}), onMarkerUp(key)
  constructor(container, callbacks) {
    this.container = container;
    this.cb = callbacks;
    // A software WebGL (SwiftShader, llvmpipe: headless browsers, VMs) spends most of a frame on
    // multisampling: there the edges stay jagged and drags stay interactive.
    this.softwareGl = isSoftwareWebGl();
    this.renderer = new THREE.WebGLRenderer({antialias: !this.softwareGl, preserveDrawingBuffer: true});
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.renderer.domElement.className = 'gl';
    this.renderer.domElement.dataset.testid = 'model-canvas';
    container.appendChild(this.renderer.domElement);
    this.overlay = document.createElement('canvas');
    this.overlay.className = 'overlay';
    container.appendChild(this.overlay);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x2a2d34);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x555566, 1.6));
    this.headlight = new THREE.DirectionalLight(0xffffff, 1.4);
    this.camera.add(this.headlight);
    this.headlight.position.set(0.3, 0.4, 1);
    this.scene.add(this.camera);

    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = false;
    this.controls.addEventListener('change', () => {
      this.cameraVersion++;
      this.requestRender();
    });

    this.texture = null;         // the atlas texture shown: previewTexture or fullTexture
    this.previewTexture = null;  // half-size frames during drags, no mipmaps
    this.fullTexture = null;
    // Physically based shading on a GPU; Lambert (per-vertex-cheap, a third of the fragment work)
    // on a software rasterizer.
    const Material = this.softwareGl ? THREE.MeshLambertMaterial : THREE.MeshStandardMaterial;
    const pbr = this.softwareGl ? {} : {metalness: 0};
    this.textureMaterial = new Material({color: 0xffffff, ...(this.softwareGl ? {} : {roughness: 0.85}), ...pbr});
    this.heatMaterial = new Material({vertexColors: true, ...(this.softwareGl ? {} : {roughness: 0.9}), ...pbr});
    this.plainMaterial = new Material({color: 0xb8bcc6, ...(this.softwareGl ? {} : {roughness: 0.9}), ...pbr});
    this.shading = 'texture';
    this.mesh = null;
    this.vertexIds = null;       // the GLB's _VERTEX_ID attribute: server vertex of each GLB vertex
    this.glbOfVertex = null;     // server vertex -> one GLB vertex (Int32Array, -1: none)
    this.numServerVertices = 0;
    this.fitPoints = null;       // the points the last fit() looked at (world positions) or null
    this.markers = [];
    this.markerScreen = [];  // [{key, x, y, visible}] after the last render
    this.raycaster = new THREE.Raycaster();
    this.raycaster.firstHitOnly = true;  // three-mesh-bvh: only the nearest hit is ever used
    this.renderPending = false;
    // Marker occlusion (a raycast per marker: milliseconds on a big mesh) is cached per marker
    // point and camera position, and recomputed only once the camera rests.
    this.cameraVersion = 0;
    this.visibility = new Map();  // key -> {point (JSON), camera version, visible}
    this.occlusionTimer = null;
    this.occlusionNow = false;   // the camera rests: test the markers it has not tested yet
    this.drag = null;            // a marker being dragged: {key, pointerId, moved}
    this.press = null;           // a press off the markers: {x, y}, a click when it does not move
    this.renders = 0;            // frames rendered (the browser test checks none while idle)

    const dracoLoader = new DRACOLoader();
    dracoLoader.setDecoderPath(new URL('../vendor/three/examples/jsm/libs/draco/gltf/', import.meta.url).href);
    this.loader = new GLTFLoader();
    this.loader.setDRACOLoader(dracoLoader);

    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(container);
    this.installPointerHandlers();
    this.resize();
  }

  get hasMesh() {
    return this.mesh !== null;
  }

  /// Loads the mesh GLB (an Uint8Array) and fits the camera. The GLB's _VERTEX_ID attribute names
  /// the server's vertex of every GLB vertex; faces are in the server's order.
  async setMesh(bytes) {
    const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
    const gltf = await this.loader.parseAsync(buffer, '');
    let found = null;
    gltf.scene.traverse((o) => {
      if (!found && o.isMesh) found = o;
    });
    if (!found) throw new Error('the mesh frame holds no mesh');
    const geometry = found.geometry;
    const ids = geometry.getAttribute('_vertex_id');
    if (!ids) throw new Error('the mesh frame has no _VERTEX_ID attribute (server too old?)');
    if (!geometry.index) throw new Error('the mesh frame is not indexed');
    // Server vertex -> one GLB vertex at its position.
    let maxId = 0;
    for (let i = 0; i < ids.count; i++) maxId = Math.max(maxId, ids.getX(i));
    const glbOfVertex = new Int32Array(maxId + 1).fill(-1);
    for (let i = 0; i < ids.count; i++) {
      const v = ids.getX(i);
      if (glbOfVertex[v] < 0) glbOfVertex[v] = i;
    }
    if (this.mesh) {
      this.scene.remove(this.mesh);
      this.mesh.geometry.disposeBoundsTree?.();
      this.mesh.geometry.dispose();
    }
    geometry.computeBoundingSphere();
    // A BVH for picking and marker occlusion: a ray costs microseconds instead of a pass over every
    // triangle (38 ms on 240K faces in node). Indirect: the index buffer, i.e. the server's face
    // order that picking reports, stays as it is.
    geometry.computeBoundsTree = computeBoundsTree;
    geometry.disposeBoundsTree = disposeBoundsTree;
    geometry.computeBoundsTree({indirect: true});
    geometry.setAttribute('color', new THREE.Float32BufferAttribute(new Float32Array(3 * ids.count).fill(0.6), 3));
    this.mesh = new THREE.Mesh(geometry, this.material());
    this.mesh.raycast = acceleratedRaycast;
    this.vertexIds = ids;
    this.glbOfVertex = glbOfVertex;
    this.numServerVertices = maxId + 1;
    this.scene.add(this.mesh);
    this.visibility.clear();
    this.fit();
    this.requestRender();
  }

  /// The GLB vertex of every corner of server face f: faces keep the server's order.
  faceCorners(f) {
    const index = this.mesh.geometry.index;
    return [index.getX(3 * f), index.getX(3 * f + 1), index.getX(3 * f + 2)];
  }

  /// Server vertex id of every GLB vertex (Float32 ids are exact below 2^24).
  serverVertexOf(glbVertex) {
    return this.vertexIds.getX(glbVertex);
  }

  /// Fits the whole mesh in view. With `points` (world positions, e.g. the constraints' mesh
  /// ends) the camera looks at the side they are on, from slightly above; else from +Z. "Up" is
  /// the world axis (Y or Z) most perpendicular to the viewing direction, so Y-up (glTF) and
  /// Z-up (scans, CAD) models both stand upright.
  fit(points = this.fitPoints) {
    if (!this.mesh) return;
    this.fitPoints = points;
    const sphere = this.mesh.geometry.boundingSphere;
    const halfV = THREE.MathUtils.degToRad(this.camera.fov / 2);
    const halfH = Math.atan(Math.tan(halfV) * this.camera.aspect);
    const distance = sphere.radius / Math.sin(Math.min(halfV, halfH)) * 1.05;
    let dir = new THREE.Vector3(0, 0, 1);
    if (points && points.length) {
      const mean = new THREE.Vector3();
      for (const p of points) mean.add(p);
      mean.divideScalar(points.length).sub(sphere.center);
      if (mean.length() > sphere.radius * 0.05) dir = mean.normalize();
    }
    const up = Math.abs(dir.y) <= Math.abs(dir.z) + 1e-6 ? new THREE.Vector3(0, 1, 0) : new THREE.Vector3(0, 0, 1);
    // Slightly from above: tilt the direction towards "up".
    dir.addScaledVector(up, 0.3).normalize();
    this.camera.up.copy(up);
    // OrbitControls keeps the rotation to its Y-up frame from construction: refresh it.
    this.controls._quat.setFromUnitVectors(up, new THREE.Vector3(0, 1, 0));
    this.controls._quatInverse.copy(this.controls._quat).invert();
    this.controls.target.copy(sphere.center);
    this.camera.position.copy(sphere.center).addScaledVector(dir, distance);
    this.camera.near = distance / 100;
    this.camera.far = distance * 10;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.cameraVersion++;
    this.requestRender();
  }

  /// Shows an atlas frame (ImageBitmap or canvas) as the mesh's texture. Previews (half size,
  /// during drags) and full frames each keep a texture of their own, so the GPU storage is made
  /// once per size and a new frame is one upload; previews skip the mipmaps.
  setAtlas(image, {preview = false} = {}) {
    const slot = preview ? 'previewTexture' : 'fullTexture';
    let texture = this[slot];
    if (texture && (texture.image.width !== image.width || texture.image.height !== image.height)) {
      texture.dispose();  // another size: new storage
      texture = null;
    }
    if (!texture) {
      texture = new THREE.Texture(image);
      texture.flipY = false;  // glTF UVs: v down, the atlas' first row at v = 0
      texture.colorSpace = THREE.SRGBColorSpace;
      texture.wrapS = texture.wrapT = THREE.ClampToEdgeWrapping;
      texture.anisotropy = this.softwareGl ? 1 : 4;  // anisotropic filtering is costly without a GPU
      if (preview) {
        texture.generateMipmaps = false;
        texture.minFilter = THREE.LinearFilter;
      }
      this[slot] = texture;
    }
    texture.image = image;
    texture.needsUpdate = true;
    this.texture = texture;
    if (this.textureMaterial.map !== texture) {
      this.textureMaterial.map = texture;
      this.textureMaterial.needsUpdate = true;
    }
    this.requestRender();
  }

  /// 'texture' | 'heat' | 'plain'
  setShading(mode) {
    this.shading = mode;
    if (this.mesh) this.mesh.material = this.material();
    this.requestRender();
  }

  material() {
    return this.shading === 'heat' ? this.heatMaterial : this.shading === 'plain' ? this.plainMaterial : this.textureMaterial;
  }

  /// F per server vertex (numbers or null) as vertex colours, blue = low (paper Fig. 7c).
  setHeat(values) {
    if (!this.mesh) return;
    const colors = this.mesh.geometry.getAttribute('color');
    let lo = Infinity, hi = -Infinity;
    for (const v of values) if (v !== null && Number.isFinite(v)) lo = Math.min(lo, v), hi = Math.max(hi, v);
    const span = hi > lo ? hi - lo : 1;
    const c = new THREE.Color();
    for (let i = 0; i < colors.count; i++) {
      const v = values[this.serverVertexOf(i)];
      // Unreached vertices (no constraint on their component): grey.
      const [r, g, b] = v === null || v === undefined || !Number.isFinite(v) ? [0.5, 0.5, 0.5] : heatColor((v - lo) / span);
      c.setRGB(r, g, b, THREE.SRGBColorSpace);  // the ramp is in sRGB; vertex colours are linear
      colors.setXYZ(i, c.r, c.g, c.b);
    }
    colors.needsUpdate = true;
    this.requestRender();
  }

  /// World position of a protocol mesh point ({vertex} or {face, bary}), or null.
  pointPosition(point) {
    if (!this.mesh || !point) return null;
    const pos = this.mesh.geometry.getAttribute('position');
    const out = new THREE.Vector3();
    if (point.vertex !== undefined) {
      const i = this.glbOfVertex[point.vertex];
      if (i === undefined || i < 0) return null;
      return out.fromBufferAttribute(pos, i);
    }
    if (point.face === undefined || point.face >= this.mesh.geometry.index.count / 3) return null;
    const corners = this.faceCorners(point.face);
    const p = new THREE.Vector3();
    for (let k = 0; k < 3; k++) out.addScaledVector(p.fromBufferAttribute(pos, corners[k]), point.bary[k]);
    return out;
  }

  /// Markers (markers.js buildMarkers): [{key, label, color, point, selected, pending, flagged}].
  setMarkers(markers) {
    this.markers = markers;
    this.requestRender();
  }

  requestRender() {
    if (this.renderPending) return;
    this.renderPending = true;
    requestAnimationFrame(() => {
      this.renderPending = false;
      this.renderNow();
    });
  }

  renderNow() {
    this.renderer.render(this.scene, this.camera);
    this.drawMarkers();
    this.renders++;
  }

  resize() {
    const w = Math.max(1, this.container.clientWidth), h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = this.overlay.style.width = `${w}px`;
    this.renderer.domElement.style.height = this.overlay.style.height = `${h}px`;
    const dpr = this.renderer.getPixelRatio();
    this.overlay.width = Math.round(w * dpr);
    this.overlay.height = Math.round(h * dpr);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  drawMarkers() {
    const ctx = this.overlay.getContext('2d');
    const dpr = this.renderer.getPixelRatio();
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, this.overlay.width, this.overlay.height);
    this.markerScreen = [];
    if (!this.mesh) return;
    const w = this.container.clientWidth, h = this.container.clientHeight;
    let stale = false;
    for (const m of this.markers) {
      const world = this.pointPosition(m.point);
      if (!world) continue;
      const ndc = world.clone().project(this.camera);
      if (ndc.z < -1 || ndc.z > 1) continue;
      const x = (ndc.x + 1) / 2 * w, y = (1 - ndc.y) / 2 * h;
      const visible = this.markerVisible(m, world);
      stale ||= visible === null;
      this.markerScreen.push({key: m.key, x, y, visible: visible ?? true, pending: !!m.pending});
      drawMarker(ctx, x, y, m, visible === false ? 0.35 : 1);
    }
    if (stale) this.scheduleOcclusion();
  }

  // Cached occlusion of a marker: true / false, or null when not known for this point and camera.
  // A marker whose point moved (a drag) is tested at once; the camera's moves wait until it rests.
  markerVisible(m, world) {
    const point = JSON.stringify(m.point);
    const cached = this.visibility.get(m.key);
    if (cached && cached.point === point && cached.camera === this.cameraVersion) return cached.visible;
    if (!cached || cached.point !== point || this.occlusionNow) {
      const visible = this.isVisible(world);
      this.visibility.set(m.key, {point, camera: this.cameraVersion, visible});
      return visible;
    }
    return null;  // the camera moved: keep drawing it, test it when the camera rests
  }

  scheduleOcclusion() {
    clearTimeout(this.occlusionTimer);
    this.occlusionTimer = setTimeout(() => {
      this.occlusionNow = true;
      this.drawMarkers();
      this.occlusionNow = false;
    }, 150);
  }

  // A point is visible when the first surface hit from the camera towards it is (about) itself.
  isVisible(world) {
    const dir = world.clone().sub(this.camera.position);
    const distance = dir.length();
    this.raycaster.set(this.camera.position, dir.normalize());
    this.raycaster.far = distance * 1.01;
    const hit = this.raycaster.intersectObject(this.mesh, false)[0];
    return !hit || hit.distance > distance - this.mesh.geometry.boundingSphere.radius * 1e-3;
  }

  /// Raycast at client coordinates: {face, bary} of the nearest hit, or null.
  pick(clientX, clientY) {
    if (!this.mesh) return null;
    const rect = this.renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2((clientX - rect.left) / rect.width * 2 - 1, -((clientY - rect.top) / rect.height) * 2 + 1);
    this.raycaster.setFromCamera(ndc, this.camera);
    this.raycaster.far = Infinity;
    const hit = this.raycaster.intersectObject(this.mesh, false)[0];
    if (!hit) return null;
    return {face: hit.faceIndex, bary: [hit.barycoord.x, hit.barycoord.y, hit.barycoord.z]};
  }

  markerAt(clientX, clientY) {
    const rect = this.overlay.getBoundingClientRect();
    return nearestMarker(this.markerScreen.filter((m) => m.visible && !m.pending), clientX - rect.left, clientY - rect.top);
  }

  /// Screen position (client coordinates) of a marker after the last render, for tests and tools.
  markerClientPosition(key) {
    const rect = this.overlay.getBoundingClientRect();
    const m = this.markerScreen.find((s) => s.key === key);
    return m ? {x: rect.left + m.x, y: rect.top + m.y, visible: m.visible} : null;
  }

  /// Client coordinates of the projection of a world point.
  worldToClient(world) {
    const rect = this.renderer.domElement.getBoundingClientRect();
    const ndc = world.clone().project(this.camera);
    return {x: rect.left + (ndc.x + 1) / 2 * rect.width, y: rect.top + (1 - ndc.y) / 2 * rect.height};
  }

  installPointerHandlers() {
    const el = this.renderer.domElement;
    // Capture phase: a press on a marker must reach us before OrbitControls starts an orbit.
    el.addEventListener('pointerdown', (e) => {
      if (e.button !== 0) return;
      const key = this.markerAt(e.clientX, e.clientY);
      if (key) {
        e.stopImmediatePropagation();
        e.preventDefault();
        el.setPointerCapture(e.pointerId);
        this.drag = {key, pointerId: e.pointerId, moved: false};
        this.controls.enabled = false;
        this.cb.onMarkerDown?.(key);
        return;
      }
      this.press = {x: e.clientX, y: e.clientY};
    }, {capture: true});
    el.addEventListener('pointermove', (e) => {
      if (!this.drag || e.pointerId !== this.drag.pointerId) return;
      const hit = this.pick(e.clientX, e.clientY);
      if (hit) {
        this.drag.moved = true;
        this.cb.onMarkerDrag?.(this.drag.key, hit);
      }
    });
    const end = (e) => {
      if (this.drag && e.pointerId === this.drag.pointerId) {
        const key = this.drag.key;
        this.drag = null;
        this.controls.enabled = true;
        this.cb.onMarkerUp?.(key);
        return;
      }
      if (e.type === 'pointerup' && this.press && e.button === 0) {
        const moved = Math.hypot(e.clientX - this.press.x, e.clientY - this.press.y);
        this.press = null;
        if (moved < CLICK_SLOP_PX) {
          const hit = this.pick(e.clientX, e.clientY);
          if (hit) this.cb.onPick?.(hit);
        }
      }
    };
    el.addEventListener('pointerup', end);
    el.addEventListener('pointercancel', end);
  }
}

/// True when WebGL is a software rasterizer (no GPU).
export function isSoftwareWebGl() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2');
    if (!gl) return false;
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    const name = String(info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
    gl.getExtension('WEBGL_lose_context')?.loseContext();
    return /swiftshader|llvmpipe|softpipe|software/i.test(name);
  } catch (e) {
    return false;
  }
}
