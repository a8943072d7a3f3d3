// Test cases and session setup: the demo cases written by `flexistickers demo` (the mug: 25,856
// faces, 1280×960 photo, mask, 8 constraints; the cylinder: 9408 faces, 12 constraints), and a
// session made over REST the way an asset pipeline would (mesh, photo, mask, sticker, constraints).

import {execFileSync} from 'node:child_process';
import {existsSync, mkdtempSync, readFileSync, rmSync} from 'node:fs';
import {tmpdir} from 'node:os';
import {join} from 'node:path';
import {performance} from 'node:perf_hooks';

export const SCENES = ['mug', 'cylinder'];

/// Reads a case directory (model.obj, photo.png, [mask.png], constraints.json).
export function readCase(dir, name) {
  const need = ['model.obj', 'photo.png', 'constraints.json'];
  for (const f of need) if (!existsSync(join(dir, f))) throw new Error(`${dir}: no ${f} (expected the output of flexistickers demo)`);
  const constraints = JSON.parse(readFileSync(join(dir, 'constraints.json'), 'utf8'));
  if (!Array.isArray(constraints.constraints) || !constraints.constraints.length) throw new Error(`${dir}/constraints.json: no constraints`);
  const obj = readFileSync(join(dir, 'model.obj'));
  return {
    name,
    dir,
    obj,
    faces: obj.toString('latin1').split('\n').filter((l) => l.startsWith('f ')).length,
    photo: readFileSync(join(dir, 'photo.png')),
    mask: existsSync(join(dir, 'mask.png')) ? readFileSync(join(dir, 'mask.png')) : null,
    constraints,
    constraintsText: JSON.stringify(constraints),
  };
}

/// Writes the scene with `BIN demo --scene S --out TMP` and reads it; cleanup() removes it.
export function generateCase(bin, scene) {
  if (!SCENES.includes(scene)) throw new Error(`unknown scene ${scene} (${SCENES.join(', ')})`);
  const dir = mkdtempSync(join(tmpdir(), `flexistickers_load_${scene}_`));
  try {
    execFileSync(bin, ['demo', '--scene', scene, '--out', dir], {stdio: ['ignore', 'ignore', 'pipe'], timeout: 120_000});
  } catch (e) {
    rmSync(dir, {recursive: true, force: true});
    throw new Error(`${bin} demo --scene ${scene} failed: ${e.stderr?.toString() || e.message}`);
  }
  const c = readCase(dir, scene);
  c.cleanup = () => rmSync(dir, {recursive: true, force: true});
  return c;
}

export class HttpError extends Error {
  constructor(what, status, body) {
    super(`${what}: HTTP ${status} ${body.slice(0, 300)}`);
    this.status = status;
  }
}

async function call(base, method, path, body, contentType, timeoutMs = 120_000) {
  const r = await fetch(`${base}${path}`, {
    method,
    body,
    headers: body === undefined ? {} : {'Content-Type': contentType},
    signal: AbortSignal.timeout(timeoutMs),
  });
  const text = await r.text();
  if (!r.ok) throw new HttpError(`${method} ${path}`, r.status, text);
  return text ? JSON.parse(text) : null;
}

const postJson = (base, path, obj) => call(base, 'POST', path, JSON.stringify(obj), 'application/json');
const postBytes = (base, path, bytes) => call(base, 'POST', path, bytes, 'application/octet-stream');

/// One session over REST: POST /v1/sessions?format=obj, the photo and mask, a sticker, then each
/// constraint. Resolves {id, sticker, constraints: [{id, image}], timings (ms per step)}.
export async function createSession(base, c, {mode = 'affine'} = {}) {
  const timings = {};
  const step = async (name, f) => {
    const t = performance.now();
    const r = await f();
    timings[name] = Math.round((performance.now() - t) * 10) / 10;
    return r;
  };
  const session = await step('mesh', () => postBytes(base, '/v1/sessions?format=obj', c.obj));
  const id = session.id;
  const photo = await step('photo', () => postBytes(base, `/v1/sessions/${id}/images`, c.photo));
  const mask = c.mask ? await step('mask', () => postBytes(base, `/v1/sessions/${id}/images`, c.mask)) : null;
  const sticker = await step('sticker', () =>
    postJson(base, `/v1/sessions/${id}/stickers`, {image: photo.image, ...(mask ? {mask: mask.image} : {}), mode}));
  const constraints = [];
  await step('constraints', async () => {
    for (const k of c.constraints.constraints) {
      const r = await postJson(base, `/v1/sessions/${id}/stickers/${sticker.created}/constraints`, {mesh: k.mesh, image: k.image});
      constraints.push({id: r.created, image: k.image.slice()});
    }
  });
  timings.total = Object.values(timings).reduce((a, b) => a + b, 0);
  return {id, sticker: sticker.created, constraints, timings, faces: session.mesh?.faces, atlas: session.atlas};
}

export async function deleteSession(base, id) {
  try {
    const r = await fetch(`${base}/v1/sessions/${id}`, {method: 'DELETE', signal: AbortSignal.timeout(30_000)});
    await r.arrayBuffer();
    return r.status;
  } catch (e) {
    return e.message;
  }
}
