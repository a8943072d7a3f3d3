// The sticker editor in a real browser against the real server: playwright-core drives Debian's
// /usr/bin/chromium (headless, software WebGL2) on the page `flexistickers serve` serves. Opens the
// demo, places 6 constraint pairs by clicking the model and the photo, drags one, waits for new
// atlas frames and checks the model's pixels changed near that constraint and nowhere far away,
// undoes (one Ctrl+Z takes the whole drag back) and checks the pixels return; a second page on
// the share link sees an edit live; bad uploads show readable errors; the server is restarted
// under the page, an edit made while it is down reaches it after the reconnect.
//
//   node editor.browser.mjs SERVER_BINARY WEB_DIST ARTIFACT_DIR
// Exit 0: passed, 1: failed, 77: skipped (no chromium / playwright-core / web build).
// Screenshots go to ARTIFACT_DIR.
import {spawn} from 'node:child_process';
import {existsSync, mkdirSync, mkdtempSync, rmSync} from 'node:fs';
import {tmpdir} from 'node:os';
import {dirname, join} from 'node:path';
import {fileURLToPath} from 'node:url';
import assert from 'node:assert/strict';

const here = dirname(fileURLToPath(import.meta.url));
const [serverBin, webDist, artifacts = join(tmpdir(), 'flexistickers_browser_artifacts')] = process.argv.slice(2);
const CHROMIUM = process.env.FLEXI_CHROMIUM || '/usr/bin/chromium';
const skip = (why) => {
  console.log(`SKIP: ${why}`);
  process.exit(77);
};
if (!serverBin || !existsSync(serverBin)) skip(`no server binary (${serverBin})`);
if (!webDist || !existsSync(join(webDist, 'index.html')))
  skip(`the web client is not built (${webDist}): run \`npm ci --prefix web_client && npm run --prefix web_client build\``);
if (!existsSync(CHROMIUM)) skip(`${CHROMIUM} not found: apt-get install chromium`);
if (!existsSync(join(here, 'node_modules', 'playwright-core'))) skip('playwright-core is not installed: run `npm ci --prefix tests/web_client`');
const {chromium} = await import('playwright-core');
mkdirSync(artifacts, {recursive: true});

const deadline = setTimeout(() => {
  console.error('FAIL: the browser test ran past its 240 s budget');
  process.exit(1);
}, 240_000);

// ---------------------------------------------------------------------------------------------
// The server

const data = mkdtempSync(join(tmpdir(), 'flexistickers_browser_'));
let server = null;
let port = 0;

function startServer(wantPort, {dataDir = data, extra = []} = {}) {
  return new Promise((resolve, reject) => {
    const child = spawn(serverBin, ['serve', '--host', '127.0.0.1', '--port', String(wantPort), '--data', dataDir, '--web', webDist, '--render-threads', '1', ...extra],
                        {stdio: ['ignore', 'ignore', 'pipe']});
    let err = '';
    const timer = setTimeout(() => reject(new Error(`the server did not start in 60 s:\n${err}`)), 60_000);
    child.stderr.on('data', (chunk) => {
      err += chunk;
      const serving = err.match(/serving on http:\/\/127\.0\.0\.1:(\d+)/);
      const demo = err.match(/demo session: (\S+)/);
      if (serving && demo) {
        clearTimeout(timer);
        resolve({child, port: Number(serving[1]), demoUrl: demo[1], log: () => err});
      }
    });
    child.on('exit', (code) => reject(new Error(`the server exited (${code}):\n${err}`)));
  });
}

async function stopServer() {
  if (!server) return;
  const child = server.child;
  server = null;
  const exited = new Promise((r) => child.once('exit', r));
  child.kill('SIGTERM');
  await exited;
}

// ---------------------------------------------------------------------------------------------
// Page helpers

const pageErrors = [];
async function openPage(browser, url) {
  const context = await browser.newContext({viewport: {width: 1366, height: 768}, acceptDownloads: true});
  const page = await context.newPage();
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.on('console', (m) => {
    // The browser's own lines for refused requests (the bad uploads, the restart) are expected.
    if (m.type() === 'error' && !/Failed to load resource|WebSocket connection to .* failed/.test(m.text())) pageErrors.push(m.text());
  });
  await page.goto(url);
  return page;
}

const debug = (page) => page.evaluate(() => window.flexi?.debug() ?? null);

async function waitFor(page, what, predicate, timeoutMs = 30_000) {
  const start = Date.now();
  let last = null;
  while (Date.now() - start < timeoutMs) {
    last = await debug(page);
    if (last && predicate(last)) return last;
    await page.waitForTimeout(100);
  }
  throw new Error(`timed out waiting for ${what}; last state: ${JSON.stringify(last)}`);
}

// Everything on screen matches the newest revision: full frame of it shown, nothing in flight.
const settled = (d) => d.connected && d.meshLoaded && d.frameRevision >= d.latestRevision && !d.framePreview && !d.busy;

const shot = (page, name) => page.screenshot({path: join(artifacts, name)});

// Keeps a copy of the model canvas' pixels in the page under `name`.
const snapshot = (page, name) => page.evaluate((name) => {
  const c = document.querySelector('[data-testid=model-canvas]');
  const t = document.createElement('canvas');
  t.width = c.width;
  t.height = c.height;
  const ctx = t.getContext('2d');
  ctx.drawImage(c, 0, 0);
  window.__snaps ??= {};
  window.__snaps[name] = {w: c.width, h: c.height, data: ctx.getImageData(0, 0, c.width, c.height).data};
}, name);

// Mean absolute RGB difference (0..255) between two snapshots over a disc (client coordinates
// relative to the canvas) or the whole canvas, and the share of pixels that differ by > 24.
const diff = (page, a, b, disc = null) => page.evaluate(({a, b, disc}) => {
  const A = window.__snaps[a], B = window.__snaps[b];
  const c = document.querySelector('[data-testid=model-canvas]');
  const scale = A.w / c.clientWidth;
  let sum = 0, n = 0, changed = 0;
  for (let y = 0; y < A.h; y++) {
    for (let x = 0; x < A.w; x++) {
      if (disc && Math.hypot(x / scale - disc.x, y / scale - disc.y) > disc.r) continue;
      const i = 4 * (y * A.w + x);
      const d = (Math.abs(A.data[i] - B.data[i]) + Math.abs(A.data[i + 1] - B.data[i + 1]) + Math.abs(A.data[i + 2] - B.data[i + 2])) / 3;
      sum += d;
      n++;
      if (d > 24) changed++;
    }
  }
  return {mean: sum / Math.max(1, n), changed: changed / Math.max(1, n), pixels: n};
}, {a, b, disc});

// Share of model-canvas pixels that are not the view's background colour (#2a2d34).
const coverage = async (page) => {
  await snapshot(page, 'coverage');
  return page.evaluate(() => {
    const {data} = window.__snaps.coverage;
    let fg = 0;
    for (let i = 0; i < data.length; i += 4)
      if (Math.abs(data[i] - 0x2a) + Math.abs(data[i + 1] - 0x2d) + Math.abs(data[i + 2] - 0x34) > 12) fg++;
    return fg / (data.length / 4);
  });
};

const canvasRect = (page, testid) => page.evaluate((id) => {
  const r = document.querySelector(`[data-testid=${id}]`).getBoundingClientRect();
  return {x: r.left, y: r.top, w: r.width, h: r.height};
}, testid);

async function until(what, fn, timeoutMs = 10_000) {
  const t0 = Date.now();
  while (Date.now() - t0 < timeoutMs) {
    if (await fn()) return;
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error(`timed out: ${what}`);
}

// The bytes of one of the session's images, fetched by the page (GET …/images/{asset}).
const fetchAsset = (page, asset) => page.evaluate(async (asset) => {
  const res = await fetch(`/v1/sessions/${window.flexi.sessionId}/images/${asset}`);
  return Array.from(new Uint8Array(await res.arrayBuffer()));
}, asset);

const imageToClient = (page, q) => page.evaluate((q) => window.flexi.image.toClient(q), q);
const state = (page) => page.evaluate(() => window.flexi.state);
const modelMarker = (page, id) => page.evaluate((id) => window.flexi.model.markerClientPosition(id), id);

async function dragMouse(page, from, to, steps = 12) {
  await page.mouse.move(from.x, from.y);
  await page.mouse.down();
  for (let k = 1; k <= steps; k++) {
    await page.mouse.move(from.x + (to.x - from.x) * k / steps, from.y + (to.y - from.y) * k / steps);
    await page.waitForTimeout(30);
  }
  await page.mouse.up();
}

// ---------------------------------------------------------------------------------------------

const results = [];
async function step(name, fn) {
  const t0 = Date.now();
  await fn();
  results.push(`ok ${results.length + 1} - ${name} (${Date.now() - t0} ms)`);
  console.log(results[results.length - 1]);
}

let browser = null;
let exitCode = 0;
try {
  server = await startServer(0);
  port = server.port;
  const base = `http://127.0.0.1:${port}`;
  browser = await chromium.launch({executablePath: CHROMIUM,
                                   args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update']});
  let page;
  let sticker, original, added = [];

  await step('the demo opens at / with the model, the photo and a full atlas frame', async () => {
    page = await openPage(browser, `${base}/`);
    const d = await waitFor(page, 'the demo to load', (d) => settled(d) && d.photoShown && d.fullShown >= 1, 60_000);
    assert.equal(new URL(page.url()).searchParams.get('session'), new URL(server.demoUrl).searchParams.get('session'),
                 'the page went to the demo session the server printed');
    assert.ok(d.constraints >= 3, `the demo has constraints (${d.constraints})`);
    const cover = await coverage(page);
    assert.ok(cover > 0.15, `the model covers ${(100 * cover).toFixed(1)}% of its view`);
    await shot(page, '01_demo.png');
    sticker = d.selectedSticker;
    original = (await state(page)).stickers[0].constraints.length;
  });

  await step('6 constraint pairs placed by clicking the model, then the photo', async () => {
    const m = await canvasRect(page, 'model-canvas');
    const img = await page.evaluate(() => ({w: window.flexi.image.image.width, h: window.flexi.image.image.height}));
    // Like a user: click free spots (away from the points already there) on the front of the mug
    // (the middle of the model view) and in the middle of the photo.
    const spread = (candidates, taken, n, minDistance) => {
      const picked = [];
      for (let k = 0; k < n; k++) {
        let best = null, bestD = -1;
        for (const c of candidates) {
          const d = Math.min(...[...taken, ...picked].map((t) => Math.hypot(t.x - c.x, t.y - c.y)), Infinity);
          if (d > bestD) (best = c), (bestD = d);
        }
        assert.ok(bestD >= minDistance, `a free spot ${bestD.toFixed(0)} px from the others`);
        picked.push(best);
      }
      return picked;
    };
    const grid = (x0, y0, x1, y1, step) => {
      const out = [];
      for (let y = y0; y <= y1; y += step) for (let x = x0; x <= x1; x += step) out.push({x, y});
      return out;
    };
    const modelTaken = await page.evaluate(() => window.flexi.model.markerScreen.map((s) => ({x: s.x, y: s.y})));
    const modelSpots = spread(grid(m.w * 0.35, m.h * 0.35, m.w * 0.65, m.h * 0.65, 8), modelTaken, 6, 20);
    const imageTaken = (await state(page)).stickers[0].constraints.map((c) => ({x: c.image[0], y: c.image[1]}));
    const imageSpots = spread(grid(img.w * 0.3, img.h * 0.35, img.w * 0.7, img.h * 0.65, 10), imageTaken, 6, 45);
    for (let k = 0; k < 6; k++) {
      const before = (await debug(page)).constraints;
      await page.mouse.click(m.x + modelSpots[k].x, m.y + modelSpots[k].y);
      await waitFor(page, `the mesh end of pair ${k + 1}`, (d) => d.pending?.mesh && !d.pending.image, 5000);
      const q = await imageToClient(page, [imageSpots[k].x, imageSpots[k].y]);
      await page.mouse.click(q.x, q.y);
      await waitFor(page, `pair ${k + 1} in the session`, (d) => d.constraints === before + 1 && !d.pending, 10_000);
    }
    const s = (await state(page)).stickers.find((x) => x.id === sticker);
    assert.equal(s.constraints.length, original + 6);
    added = s.constraints.slice(original);
    for (const c of added) assert.ok(c.mesh.face !== undefined && c.mesh.bary.length === 3, 'mesh ends are (face, bary) from the raycast');
    await waitFor(page, 'the frame of the last pair', settled);
    const count = await page.locator('#constraint-list li').count();
    assert.equal(count, original + 6, 'the constraint list shows every pair');
    await shot(page, '02_six_pairs.png');
  });

  let dragged, dragRevision, beforeDrag;
  await step('dragging a photo point streams edits; frames (previews, then full) change the model near it', async () => {
    await waitFor(page, 'settled', settled);
    await page.waitForTimeout(300);  // the last render is on screen
    await snapshot(page, 'before');
    const d0 = await debug(page);
    dragged = added[1];
    beforeDrag = dragged.image;
    const from = await imageToClient(page, dragged.image);
    const marker = await modelMarker(page, dragged.id);
    assert.ok(marker, 'the dragged constraint has a marker on the model');
    await dragMouse(page, from, {x: from.x + 70, y: from.y + 45});
    const d1 = await waitFor(page, 'the full frame after the drag', (d) => settled(d) && d.latestRevision > d0.latestRevision);
    assert.ok(d1.latestRevision - d0.latestRevision >= 3, `the drag sent several moves (${d1.latestRevision - d0.latestRevision})`);
    assert.ok(d1.framesShown > d0.framesShown, 'new frames were shown');
    assert.ok(d1.previewsShown > d0.previewsShown, `preview frames came during the drag (${d0.previewsShown} -> ${d1.previewsShown})`);
    dragRevision = d1.revision;
    const s = (await state(page)).stickers.find((x) => x.id === sticker);
    const moved = s.constraints.find((c) => c.id === dragged.id);
    assert.ok(Math.hypot(moved.image[0] - beforeDrag[0], moved.image[1] - beforeDrag[1]) > 20, 'the server has the new position');
    await page.waitForTimeout(300);
    await snapshot(page, 'after');
    const m = await canvasRect(page, 'model-canvas');
    const near = await diff(page, 'before', 'after', {x: marker.x - m.x, y: marker.y - m.y, r: 70});
    const far = await diff(page, 'before', 'after', {x: 12, y: 12, r: 10});  // background corner
    console.log(`# pixels near the constraint: mean diff ${near.mean.toFixed(2)}/255, ${(100 * near.changed).toFixed(1)}% changed; far corner ${far.mean.toFixed(2)}`);
    assert.ok(near.changed > 0.05 && near.mean > 2, `the texture near the dragged constraint changed (${JSON.stringify(near)})`);
    assert.ok(far.mean < 0.5, `the background did not change (${JSON.stringify(far)})`);
    await shot(page, '03_after_drag.png');
  });

  await step('one Ctrl+Z takes the whole drag back and the pixels return', async () => {
    await page.locator('body').click({position: {x: 5, y: 760}});  // focus the page, off the views
    await page.keyboard.press('Control+z');
    await waitFor(page, 'the undo and its frame', (d) => settled(d) && d.revision > dragRevision);
    const s = (await state(page)).stickers.find((x) => x.id === sticker);
    const back = s.constraints.find((c) => c.id === dragged.id);
    assert.deepEqual(back.image, beforeDrag, 'the constraint is back where it was before the drag');
    await page.waitForTimeout(300);
    await snapshot(page, 'undone');
    const all = await diff(page, 'before', 'undone');
    console.log(`# after undo: mean diff to before the drag ${all.mean.toFixed(3)}/255 over the canvas`);
    assert.ok(all.mean < 0.5 && all.changed < 0.003, `the model looks as before the drag (${JSON.stringify(all)})`);
    await shot(page, '04_undone.png');
  });

  await step('dragging a model point moves the mesh end (undo restores it); Delete removes the selected pair, undo/redo; arrow-key nudges', async () => {
    const target = added[4];
    const marker = await modelMarker(page, target.id);
    assert.ok(marker?.visible, 'the pair has a visible marker on the model');
    const r0 = (await debug(page)).revision;
    await dragMouse(page, marker, {x: marker.x + 25, y: marker.y - 20}, 6);
    await waitFor(page, 'the mesh move', (d) => settled(d) && d.revision > r0);
    const find = async (id) => (await state(page)).stickers.find((x) => x.id === sticker).constraints.find((c) => c.id === id);
    const moved = await find(target.id);
    assert.notDeepEqual(moved.mesh, target.mesh, 'the mesh end moved');
    assert.deepEqual(moved.image, target.image, 'the photo end stayed');
    // The drag's last move may still be on its way when the first one has settled: wait until the
    // whole gesture is in, then undo it.
    await page.waitForTimeout(300);
    await waitFor(page, 'the whole mesh drag', (d) => settled(d));
    const r1 = (await debug(page)).revision;
    await page.keyboard.press('Control+z');
    await waitFor(page, 'the undo', (d) => settled(d) && d.revision > r1);
    assert.deepEqual((await find(target.id)).mesh, target.mesh, 'one undo restores the mesh end');

    const victim = added[5];
    const at = await imageToClient(page, victim.image);
    await page.mouse.click(at.x, at.y);  // selects the pair
    await page.waitForTimeout(100);
    assert.ok(await page.locator(`#constraint-list li.selected[data-constraint="${victim.id}"]`).count() === 1, 'the pair is selected');
    const n = (await debug(page)).constraints;
    await page.keyboard.press('Delete');
    await waitFor(page, 'the delete', (d) => d.constraints === n - 1);
    assert.equal(await find(victim.id), undefined);
    await page.keyboard.press('Control+z');
    await waitFor(page, 'undo of the delete', (d) => d.constraints === n);
    assert.deepEqual((await find(victim.id)).image, victim.image, 'the pair is back with its id');
    await page.keyboard.press('Control+Shift+z');
    await waitFor(page, 'redo of the delete', (d) => d.constraints === n - 1);
    await page.keyboard.press('Control+z');
    await waitFor(page, 'settled with the pair back', (d) => d.constraints === n && settled(d));
    // Arrow keys nudge the selected pair's photo point; the burst is one undo step.
    await page.mouse.click(at.x, at.y);
    await page.waitForTimeout(100);
    for (const k of ['ArrowRight', 'ArrowRight', 'Shift+ArrowDown', 'ArrowLeft']) await page.keyboard.press(k);
    await until('the nudges', async () => {
      const c = await find(victim.id);
      return Math.abs(c.image[0] - (victim.image[0] + 1)) < 1e-6 && Math.abs(c.image[1] - (victim.image[1] + 10)) < 1e-6;
    });
    await waitFor(page, 'settled after the nudges', settled);
    await page.keyboard.press('Control+z');
    await until('one undo for the burst', async () => {
      const c = await find(victim.id);
      return c.image[0] === victim.image[0] && c.image[1] === victim.image[1];
    });
  });

  await step('a second page on the share link sees the first page\'s edits live', async () => {
    const second = await openPage(browser, page.url());
    await waitFor(second, 'the second page to load', (d) => settled(d) && d.photoShown);
    await second.evaluate(() => window.flexi.model.fit());
    const r0 = (await debug(page)).revision;
    const target = added[2];
    const from = await imageToClient(page, target.image);
    await dragMouse(page, from, {x: from.x - 60, y: from.y + 30}, 8);
    const d = await waitFor(page, 'the drag on page 1', (d) => settled(d) && d.revision > r0);
    await waitFor(second, 'page 2 to catch up', (e) => settled(e) && e.revision >= d.revision);
    const s1 = (await state(page)).stickers.find((x) => x.id === sticker);
    const s2 = (await state(second)).stickers.find((x) => x.id === sticker);
    assert.deepEqual(s2.constraints.find((c) => c.id === target.id).image, s1.constraints.find((c) => c.id === target.id).image);
    const d2 = await debug(second);
    assert.ok(d2.frameRevision >= d.revision, 'page 2 shows a frame of the new revision');
    await shot(second, '05_second_page.png');
    await second.context().close();
  });

  await step('bad uploads show readable errors and change nothing', async () => {
    const r0 = (await debug(page)).revision;
    await page.setInputFiles('#sticker-file', {name: 'broken.png', mimeType: 'image/png', buffer: Buffer.from('this is not a PNG file')});
    const toast = page.locator('[data-testid=toast]', {hasText: 'Photo not added'});
    await toast.first().waitFor({timeout: 10_000});
    const text = await toast.first().textContent();
    assert.match(text, /broken\.png/);
    assert.match(text, /HTTP 4\d\d/);
    await page.setInputFiles('#model-file', {name: 'broken.obj', mimeType: 'text/plain', buffer: Buffer.from('v 0 0\nf 1 2 x\n')});
    const toast2 = page.locator('[data-testid=toast]', {hasText: 'Model not accepted'});
    await toast2.first().waitFor({timeout: 10_000});
    assert.match(await toast2.first().textContent(), /broken\.obj.*HTTP 4\d\d/);
    await shot(page, '06_bad_uploads.png');
    const d = await debug(page);
    assert.equal(d.revision, r0, 'nothing changed in the session');
    assert.equal(d.session, new URL(page.url()).searchParams.get('session'));
    assert.ok(d.connected, 'still connected to the same session');
  });

  await step('views: the F heat map colours the model, the overlay draws the mapped mesh on the photo, the atlas tab', async () => {
    await waitFor(page, 'settled', settled);
    await page.locator('body').click({position: {x: 5, y: 760}});
    await page.waitForTimeout(200);
    await snapshot(page, 'texture');
    await page.keyboard.press('h');
    await waitFor(page, 'the mapping for the heat map', (d) => d.mappingRevision !== null && d.mappingRevision >= d.revision);
    // The client's numbering is the server's: T interpolated at a clicked pair's (face, bary) from
    // the server's per-vertex mapping, through the GLB's face corners and _VERTEX_ID, lands next
    // to the pair's photo point (the mapping nearly interpolates its constraints); a face off by
    // one, or ids off, land far away.
    const landing = await page.evaluate(() => {
      const app = window.flexi, m = app.mapping, s = app.currentSticker();
      const at = (face, bary) => {
        const ids = app.model.faceCorners(face).map((v) => app.model.serverVertexOf(v));
        return [0, 1].map((k) => bary[0] * m.vertices[ids[0]][k] + bary[1] * m.vertices[ids[1]][k] + bary[2] * m.vertices[ids[2]][k]);
      };
      const err = [], wrong = [];
      let vertexMax = 0;  // the demo's vertex constraints, for the server's maximum over all
      for (const c of s.constraints) {
        if (c.mesh.face === undefined) {
          const q = m.vertices[c.mesh.vertex];
          vertexMax = Math.max(vertexMax, Math.hypot(q[0] - c.image[0], q[1] - c.image[1]));
          continue;
        }
        const q = at(c.mesh.face, c.mesh.bary), w = at((c.mesh.face + 997) % (app.meshFaces.length / 3), c.mesh.bary);
        err.push(Math.hypot(q[0] - c.image[0], q[1] - c.image[1]));
        wrong.push(Math.hypot(w[0] - c.image[0], w[1] - c.image[1]));
      }
      return {err, wrong, vertexMax, constraintErrorMax: m.stats.constraintErrorMax};
    });
    // The server measures the same thing (stats.constraintErrorMax: |T(p_i) - q_i| at its own
    // faces): the largest of ours is exactly its number.
    const ours = Math.max(landing.vertexMax, ...landing.err);
    assert.ok(Math.abs(ours - landing.constraintErrorMax) < 0.05,
              `the client's (face, bary) -> T agrees with the server's (${ours} vs ${landing.constraintErrorMax})`);
    assert.ok(landing.wrong.filter((w, i) => w > 2 * landing.err[i]).length >= landing.err.length - 1, 'another face lands elsewhere');
    console.log(`# T at the clicked (face, bary): error ${landing.err.map((e) => e.toFixed(1)).join(', ')} px (server: constraint error max ${landing.constraintErrorMax.toFixed(1)} px); with another face ${landing.wrong.map((e) => e.toFixed(0)).join(', ')} px`);
    await page.waitForTimeout(300);
    await snapshot(page, 'heat');
    const heat = await diff(page, 'texture', 'heat');
    assert.ok(heat.changed > 0.1, `the heat map recoloured the model (${JSON.stringify(heat)})`);
    await shot(page, '07_heat_map.png');
    // Blue near the constraints (the front), warmer (green, yellow, red) far from them: orbit the
    // model half a turn (a drag on the view) to look at its back.
    const mv = await canvasRect(page, 'model-canvas');
    await dragMouse(page, {x: mv.x + 0.15 * mv.w, y: mv.y + 0.92 * mv.h}, {x: mv.x + 0.15 * mv.w + mv.h / 2, y: mv.y + 0.92 * mv.h}, 10);
    await page.waitForTimeout(300);
    await snapshot(page, 'heat_back');
    await shot(page, '07_heat_map_back.png');
    const ramp = await page.evaluate(() => {
      const front = window.__snaps.heat.data, back = window.__snaps.heat_back.data;
      let blue = 0, warm = 0;
      for (let i = 0; i < front.length; i += 4) if (front[i + 2] > 120 && front[i] < 90 && front[i + 2] > front[i + 1]) blue++;
      for (let i = 0; i < back.length; i += 4) if (back[i + 1] > 120 && back[i + 2] < 100) warm++;
      return {blue, warm};
    });
    await page.keyboard.press('f');  // fit: the front again
    assert.ok(ramp.blue > 500 && ramp.warm > 500, `heat ramp pixels: blue on the front, warm on the back ${JSON.stringify(ramp)}`);
    await page.keyboard.press('h');
    await page.waitForTimeout(300);
    await snapshot(page, 'texture_again');
    assert.ok((await diff(page, 'texture', 'texture_again')).mean < 0.5, 'back to the texture');

    const imagePixels = () => page.evaluate(() => {
      const c = document.querySelector('[data-testid=image-canvas]');
      return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data.filter((_, i) => i % 4 === 1));
    });
    const plain = await imagePixels();
    await page.keyboard.press('m');
    await waitFor(page, 'the mapping for the overlay', (d) => d.mappingRevision !== null);
    await page.waitForTimeout(400);
    const wired = await imagePixels();
    let changed = 0;
    for (let i = 0; i < plain.length; i++) if (Math.abs(plain[i] - wired[i]) > 20) changed++;
    assert.ok(changed / plain.length > 0.01, `the overlay drew the mesh mapped by T (${(100 * changed / plain.length).toFixed(2)}% of the photo view)`);
    await shot(page, '08_mapping_overlay.png');
    await page.keyboard.press('m');

    await page.locator('label:has(input[name=image-tab][value=atlas])').click();
    await page.waitForTimeout(300);
    const atlas = await page.evaluate(() => ({shown: window.flexi.image.image === window.flexi.atlasImage, w: window.flexi.image.image?.width}));
    assert.ok(atlas.shown && atlas.w >= 256, `the atlas tab shows the atlas (${JSON.stringify(atlas)})`);
    await shot(page, '09_atlas.png');
    await page.locator('label:has(input[name=image-tab][value=photo])').click();
    await waitFor(page, 'the photo again', (d) => d.photoShown);
  });

  await step('stickers: add a photo with the file picker, rename, reorder, mode, D-Buffer, culling, mask, delete, drop', async () => {
    const s0 = await state(page);
    const photo = await fetchAsset(page, s0.stickers[0].image);
    await page.setInputFiles('#sticker-file', {name: 'second photo.png', mimeType: 'image/png', buffer: Buffer.from(photo)});
    const d1 = await waitFor(page, 'the new sticker', (d) => d.stickers === 2 && d.selectedSticker !== sticker && d.photoShown);
    const second = d1.selectedSticker;
    const find = async () => (await state(page)).stickers.find((x) => x.id === second);
    assert.equal((await find()).name, 'second photo.png');
    // A hostile name is stored exactly as given and shown as text, never as markup.
    const hostile = '<img src=x onerror="window.__pwned=1"><script>window.__pwned=2</script>\u0000<b>end</b>';
    page.once('dialog', (dialog) => dialog.accept(hostile));
    await page.locator(`#sticker-list li[data-sticker="${second}"] button[title="Rename"]`).click();
    await until('the hostile name', async () => (await find())?.name === hostile);
    const shown = await page.evaluate((id) => {
      const li = document.querySelector(`#sticker-list li[data-sticker="${id}"]`);
      return {text: li.textContent, markup: li.querySelectorAll('img, script, b').length, pwned: window.__pwned ?? null};
    }, second);
    assert.ok(shown.text.includes('<img src=x onerror="window.__pwned=1"><script>'), `shown as: ${shown.text}`);
    assert.equal(shown.markup, 0, 'the name became elements');
    assert.equal(shown.pwned, null, 'the name ran as script');
    // Rename (a prompt), reorder (the list's top is painted last), mode, D-Buffer.
    page.once('dialog', (dialog) => dialog.accept('Back label'));
    await page.locator(`#sticker-list li[data-sticker="${second}"] button[title="Rename"]`).click();
    await until('renamed', async () => (await find())?.name === 'Back label');
    await page.locator(`#sticker-list li[data-sticker="${second}"] button[title^="Paint earlier"]`).click();
    await until('reordered', async () => (await state(page)).stickers[0].id === second);
    await page.selectOption('#opt-mode', 'similarity');
    await until('mode', async () => (await find()).mode === 'similarity');
    await page.locator('#opt-dbuffer').uncheck();
    await until('D-Buffer off', async () => (await find()).dbuffer === false);
    await page.locator('#opt-cull').uncheck();
    await until('culling off', async () => (await find()).local_cull === false);
    // A mask of the photo's size (the demo sticker's own), then cleared.
    assert.ok(s0.stickers[0].mask, 'the demo sticker has a silhouette mask');
    const mask = await fetchAsset(page, s0.stickers[0].mask);
    await page.setInputFiles('#mask-file', {name: 'mask.png', mimeType: 'image/png', buffer: Buffer.from(mask)});
    await until('mask set', async () => (await find()).mask === s0.stickers[0].mask);
    assert.equal(await page.locator('#opt-mask-state').textContent(), 'set');
    await page.locator('#opt-mask-clear').click();
    await until('mask cleared', async () => (await find()).mask === null);
    const text = await page.locator('#sticker-list').textContent();
    assert.match(text, /Back label/);
    await shot(page, '10_two_stickers.png');
    page.once('dialog', (dialog) => dialog.accept());
    await page.locator(`#sticker-list li[data-sticker="${second}"] button[title="Delete this sticker"]`).click();
    await waitFor(page, 'the delete', (d) => d.stickers === 1 && d.selectedSticker === sticker);
    // A photo dropped on the page adds a sticker too; undo takes it away.
    const dropped = await page.evaluateHandle((bytes) => {
      const dt = new DataTransfer();
      dt.items.add(new File([new Uint8Array(bytes)], 'dropped.png', {type: 'image/png'}));
      return dt;
    }, photo);
    await page.dispatchEvent('#drop-zone', 'drop', {dataTransfer: dropped});
    const d2 = await waitFor(page, 'the dropped photo\'s sticker', (d) => d.stickers === 2 && d.selectedSticker !== sticker);
    assert.equal((await state(page)).stickers.find((x) => x.id === d2.selectedSticker).name, 'dropped.png');
    await page.locator('body').click({position: {x: 5, y: 760}});
    await page.keyboard.press('Control+z');
    await waitFor(page, 'the undo of the drop', (d) => d.stickers === 1 && d.selectedSticker === sticker);
    await waitFor(page, 'settled', settled);
  });

  await step('exports: the GLB and the atlas PNG download', async () => {
    const grab = async (button) => {
      const [download] = await Promise.all([page.waitForEvent('download', {timeout: 20_000}), page.locator(button).click()]);
      const path = await download.path();
      const {readFileSync} = await import('node:fs');
      return {name: download.suggestedFilename(), bytes: readFileSync(path)};
    };
    const glb = await grab('#export-glb');
    assert.equal(glb.name, 'flexistickers.glb');
    assert.equal(glb.bytes.subarray(0, 4).toString('latin1'), 'glTF', 'a GLB');
    assert.equal(glb.bytes.readUInt32LE(8), glb.bytes.length, 'its declared length');
    const png = await grab('#export-png');
    assert.equal(png.name, 'flexistickers_atlas.png');
    assert.deepEqual([...png.bytes.subarray(0, 8)], [0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a], 'a PNG');
    console.log(`# exports: GLB ${glb.bytes.length} bytes, atlas PNG ${png.bytes.length} bytes`);
  });

  await step('the help panel (?) lists the keyboard shortcuts', async () => {
    await page.locator('body').click({position: {x: 5, y: 760}});
    await page.keyboard.press('Shift+Slash');
    await page.locator('#help[open]').waitFor({timeout: 5000});
    const text = await page.locator('#help').textContent();
    for (const key of ['Delete', 'Esc', 'Ctrl', 'Shift', 'heat map', 'mapping overlay']) assert.ok(text.includes(key), `help mentions ${key}`);
    await shot(page, '11_help.png');
    await page.keyboard.press('Escape');
    await page.locator('#help:not([open])').waitFor({state: 'attached', timeout: 5000});
  });

  await step('idle: nothing is rendered while nothing changes', async () => {
    await waitFor(page, 'settled', settled);
    await page.waitForTimeout(500);
    const before = await page.evaluate(() => ({model: window.flexi.model.renders, image: window.flexi.image.draws}));
    await page.waitForTimeout(1500);
    const after = await page.evaluate(() => ({model: window.flexi.model.renders, image: window.flexi.image.draws}));
    assert.deepEqual(after, before, 'no render loop');
  });

  await step('the server restarts under the page: an edit made while it is down arrives after the reconnect', async () => {
    const r0 = (await debug(page)).revision;
    await stopServer();
    await waitFor(page, 'the page to notice', (d) => !d.connected, 10_000);
    const banner = await page.locator('#banner').textContent();
    assert.match(banner, /Connection lost/);
    const target = added[3];
    const from = await imageToClient(page, target.image);
    await dragMouse(page, from, {x: from.x + 40, y: from.y - 30}, 6);
    const local = (await page.evaluate((k) => window.flexi.overrides.get(k), `${sticker}/${target.id}`));
    assert.ok(local?.image, 'the drag is kept locally while offline');
    await shot(page, '12_offline.png');
    server = await startServer(port);
    const d = await waitFor(page, 'the reconnect and the queued edit', (d) => settled(d) && d.revision > r0, 30_000);
    const s = (await state(page)).stickers.find((x) => x.id === sticker);
    const c = s.constraints.find((x) => x.id === target.id);
    assert.ok(Math.abs(c.image[0] - local.image[0]) < 0.01 && Math.abs(c.image[1] - local.image[1]) < 0.01,
              `the server has the offline edit (${c.image} vs ${local.image})`);
    assert.ok(await page.locator('#banner').isHidden(), 'the banner is gone');
    await shot(page, '13_reconnected.png');
    console.log(`# reconnected at revision ${d.revision}`);
  });

  await step('a model uploaded with the file picker becomes a new session; Demo goes back', async () => {
    // A UV sphere as OBJ, made here.
    const lines = [];
    const rings = 12, segs = 24;
    for (let i = 0; i <= rings; i++)
      for (let j = 0; j < segs; j++) {
        const t = Math.PI * i / rings, p = 2 * Math.PI * j / segs;
        lines.push(`v ${Math.sin(t) * Math.cos(p)} ${Math.cos(t)} ${Math.sin(t) * Math.sin(p)}`);
      }
    for (let i = 0; i < rings; i++)
      for (let j = 0; j < segs; j++) {
        const a = i * segs + j + 1, b = i * segs + (j + 1) % segs + 1, c = a + segs, d = b + segs;
        if (i > 0) lines.push(`f ${a} ${b} ${d}`);
        if (i < rings - 1) lines.push(`f ${a} ${d} ${c}`);
      }
    const demo = (await debug(page)).session;
    await page.setInputFiles('#model-file', {name: 'sphere.obj', mimeType: 'text/plain', buffer: Buffer.from(lines.join('\n') + '\n')});
    const d = await waitFor(page, 'the new session', (d) => d.session !== demo && d.meshLoaded && d.connected && d.revision === 0, 60_000);
    assert.equal(new URL(page.url()).searchParams.get('session'), d.session, 'the page URL names the new session');
    assert.equal(d.stickers, 0);
    assert.ok(await coverage(page) > 0.05, 'the sphere is on screen');
    await shot(page, '14_new_session.png');
    await page.locator('#open-demo').click();
    await waitFor(page, 'the demo again', (e) => e.session === demo && settled(e) && e.photoShown);
  });

  await step('a server with --token: the link with the token works, a wrong one says so', async () => {
    const tokenData = mkdtempSync(join(tmpdir(), 'flexistickers_browser_token_'));
    const guarded = await startServer(0, {dataDir: tokenData, extra: ['--token', 's3cret']});
    try {
      const ok = await openPage(browser, `http://127.0.0.1:${guarded.port}/?token=s3cret`);
      await waitFor(ok, 'the demo behind the token', (d) => settled(d) && d.photoShown, 60_000);
      await ok.context().close();
      const wrong = await openPage(browser, `http://127.0.0.1:${guarded.port}/?token=nope`);
      await wrong.locator('#banner', {hasText: 'not accepted'}).waitFor({timeout: 10_000});
      assert.equal((await debug(wrong)).session, null);
      await wrong.context().close();
    } finally {
      const exited = new Promise((r) => guarded.child.once('exit', r));
      guarded.child.kill('SIGTERM');
      await exited;
      rmSync(tokenData, {recursive: true, force: true});
    }
  });

  await step('no script errors on the pages', async () => {
    assert.deepEqual(pageErrors, []);
  });
} catch (e) {
  exitCode = 1;
  console.error(`FAIL: ${e.stack ?? e}`);
  if (server) console.error(`server log:\n${server.log()}`);
} finally {
  if (browser) await browser.close().catch(() => {});
  await stopServer().catch(() => {});
  rmSync(data, {recursive: true, force: true});
  clearTimeout(deadline);
}
console.log(`${results.length} steps passed; screenshots in ${artifacts}`);
process.exit(exitCode);
