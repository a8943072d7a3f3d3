// Checks protocol/examples against protocol/schemas with the reference JSON Schema validator
// (ajv, draft 2020-12), and protocol/openapi.json (JSON, every $ref resolves, its component
// schemas agree with the examples). Exit 77 (skipped) when ajv is not installed: tools/test.sh
// installs it (npm ci --prefix tests/protocol).
//
//   constraints/, mapping/, edits/: valid/*.json must validate; invalid/*.json must be rejected
//     when expected_errors.json says schema_rejects=true and accepted when it says false.
//   ws/client/*.json against ws_client_message, ws/server/*.json against ws_server_message; every
//     valid edit is also a valid client message, alone and with a "seq".
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const protocolDir = process.argv[2];
if (!protocolDir) {
  console.log('usage: node validate_examples.mjs PROTOCOL_DIR');
  process.exit(2);
}
const require = createRequire(path.join(path.dirname(new URL(import.meta.url).pathname), 'package.json'));
let Ajv2020;
try {
  Ajv2020 = require('ajv/dist/2020').default;
} catch (e) {
  console.log('SKIP: ajv is not installed (npm ci --prefix tests/protocol)');
  process.exit(77);
}
const readJson = (p) => JSON.parse(fs.readFileSync(p, 'utf8'));
const listJson = (dir) => (fs.existsSync(dir) ? fs.readdirSync(dir).filter((f) => f.endsWith('.json')).sort() : []);
let failures = 0, checked = 0;
const fail = (what, ...details) => { failures++; console.log(`FAIL ${what}`, ...details); };

// Every schema is registered under its $id, so that cross-file $refs ("constraints.schema.json#/$defs/meshPoint") resolve.
const ajv = new Ajv2020({ allErrors: true, strict: true });
const schemaFiles = listJson(path.join(protocolDir, 'schemas'));
const schemas = {};
for (const f of schemaFiles) {
  schemas[f] = readJson(path.join(protocolDir, 'schemas', f));
  ajv.addSchema(schemas[f]);
}
const validator = (file) => {
  const v = ajv.getSchema(schemas[file].$id);
  if (!v) throw new Error(`schema ${file} did not compile`);
  return v;
};

function checkValid(validate, doc, what) {
  checked++;
  if (!validate(doc)) fail(`${what} should be valid:`, ajv.errorsText(validate.errors));
}

function checkDir(schemaFile, exampleDir) {
  const validate = validator(schemaFile);
  const base = path.join(protocolDir, 'examples', exampleDir);
  const validDir = fs.existsSync(path.join(base, 'valid')) ? path.join(base, 'valid') : base;
  const valid = listJson(validDir);
  if (valid.length === 0) fail(`${exampleDir}: no valid examples`);
  for (const f of valid) checkValid(validate, readJson(path.join(validDir, f)), `${exampleDir}/${f}`);
  const invalidDir = path.join(base, 'invalid');
  if (!fs.existsSync(invalidDir)) return;
  const manifest = readJson(path.join(base, 'expected_errors.json')).cases;
  const files = listJson(invalidDir);
  for (const f of Object.keys(manifest))
    if (!files.includes(f)) fail(`${exampleDir}/expected_errors.json names ${f}, which is not in invalid/`);
  for (const f of files) {
    const expect = manifest[f];
    if (!expect) { fail(`${exampleDir}/invalid/${f}: not in expected_errors.json`); continue; }
    if (expect.schema_rejects === null) continue;  // not JSON, or beyond what JSON Schema sees
    let doc;
    try { doc = readJson(path.join(invalidDir, f)); } catch { fail(`${exampleDir}/invalid/${f}: not JSON, but schema_rejects is not null`); continue; }
    checked++;
    const ok = validate(doc);
    if (ok === expect.schema_rejects)
      fail(`${exampleDir}/invalid/${f}: schema ${ok ? 'accepted' : 'rejected'} it, manifest says schema_rejects=${expect.schema_rejects}`);
  }
}

checkDir('constraints.schema.json', 'constraints');
checkDir('mapping.schema.json', 'mapping');
checkDir('edit.schema.json', 'edits');

// WebSocket messages.
const client = validator('ws_client_message.schema.json');
const server = validator('ws_server_message.schema.json');
const wsDir = path.join(protocolDir, 'examples', 'ws');
const clientOps = new Set(), serverOps = new Set();
for (const f of listJson(path.join(wsDir, 'client'))) {
  const doc = readJson(path.join(wsDir, 'client', f));
  clientOps.add(doc.op);
  checkValid(client, doc, `ws/client/${f}`);
}
for (const f of listJson(path.join(wsDir, 'server'))) {
  const doc = readJson(path.join(wsDir, 'server', f));
  serverOps.add(doc.op);
  checkValid(server, doc, `ws/server/${f}`);
}
// One example at least of every message of the protocol.
// (The edits are covered by edits/valid below; ws/client needs the others and one edit at least.)
const editOpList = schemas['edit.schema.json'].properties.op.enum;
for (const op of schemas['ws_client_message.schema.json'].properties.op.enum)
  if (!editOpList.includes(op) && !clientOps.has(op)) fail(`ws/client: no example of op "${op}"`);
if (![...clientOps].some((op) => editOpList.includes(op))) fail('ws/client: no example of an edit');
for (const op of schemas['ws_server_message.schema.json'].properties.op.enum)
  if (!serverOps.has(op)) fail(`ws/server: no example of op "${op}"`);
// The messages are closed: a field the server does not know is refused.
for (const [validate, dir] of [[client, 'client'], [server, 'server']])
  for (const f of listJson(path.join(wsDir, dir))) {
    checked++;
    if (validate({ ...readJson(path.join(wsDir, dir, f)), bogus: 1 })) fail(`ws/${dir}/${f} with an unknown field: accepted`);
  }
// Every edit is a client message, with or without seq; a non-integer seq is not.
const editsDir = path.join(protocolDir, 'examples', 'edits');
for (const f of listJson(path.join(editsDir, 'valid'))) {
  const doc = readJson(path.join(editsDir, 'valid', f));
  checkValid(client, doc, `edits/valid/${f} as a client message`);
  checkValid(client, { ...doc, seq: 7 }, `edits/valid/${f} with seq as a client message`);
  checked++;
  if (client({ ...doc, seq: 'x' })) fail(`edits/valid/${f} with seq "x": the client schema accepted it`);
}
// The ws/server schema's error and edit schema's ops must match what the client schema lists.
{
  const editOps = schemas['edit.schema.json'].properties.op.enum;
  const clientEnum = schemas['ws_client_message.schema.json'].properties.op.enum;
  checked++;
  if (JSON.stringify([...editOps, 'get_mapping', 'ping']) !== JSON.stringify(clientEnum))
    fail('ws_client_message op enum is not edit.schema.json\'s ops plus get_mapping and ping');
}

// OpenAPI: valid JSON, every $ref resolves (inside the document), and its schemas agree with the
// golden examples: the Edit body accepts and rejects exactly what edit.schema.json does.
const openapiPath = path.join(protocolDir, 'openapi.json');
let openapi = null;
try {
  openapi = readJson(openapiPath);
  checked++;
} catch (e) {
  fail(`openapi.json does not parse: ${e.message}`);
}
if (openapi) {
  if (!/^3\.[01]\./.test(openapi.openapi || '')) fail(`openapi.json: "openapi" is ${openapi.openapi}, expected 3.0.x or 3.1.x`);
  const resolvePointer = (doc, ref) => {
    if (!ref.startsWith('#')) return undefined;
    let node = doc;
    for (const raw of ref.slice(1).split('/').slice(1)) {
      const key = decodeURIComponent(raw).replace(/~1/g, '/').replace(/~0/g, '~');
      if (node === null || typeof node !== 'object' || !(key in node)) return undefined;
      node = node[key];
    }
    return node;
  };
  let refs = 0;
  const walk = (node, where) => {
    if (Array.isArray(node)) return node.forEach((x, i) => walk(x, `${where}/${i}`));
    if (node === null || typeof node !== 'object') return;
    for (const [k, v] of Object.entries(node)) {
      if (k === '$ref' && typeof v === 'string') {
        refs++;
        if (resolvePointer(openapi, v) === undefined) fail(`openapi.json: $ref ${v} at ${where} does not resolve`);
      } else {
        walk(v, `${where}/${k}`);
      }
    }
  };
  walk(openapi, '#');
  checked++;
  // Every route of the server is described (server/app/api.h).
  const routes = {
    '/v1/sessions': ['post'], '/v1/sessions/{id}': ['get'], '/v1/sessions/{id}/images': ['post'],
    '/v1/sessions/{id}/edits': ['post'], '/v1/sessions/{id}/stickers': ['post'],
    '/v1/sessions/{id}/stickers/{sticker}': ['patch', 'delete'],
    '/v1/sessions/{id}/stickers/{sticker}/constraints': ['post'],
    '/v1/sessions/{id}/stickers/{sticker}/constraints/{constraint}': ['patch', 'delete'],
    '/v1/sessions/{id}/undo': ['post'], '/v1/sessions/{id}/redo': ['post'], '/v1/sessions/{id}/atlas': ['get'],
    '/v1/sessions/{id}/model.glb': ['get'], '/v1/sessions/{id}/model.zip': ['get'], '/v1/sessions/{id}/mapping': ['get'], '/v1/texture': ['post'],
    '/v1/sessions/{id}/images/{asset}': ['get', 'head'], '/v1/demo': ['get'],
    '/v1/openapi.json': ['get'], '/healthz': ['get'], '/readyz': ['get'], '/metrics': ['get'],
  };
  for (const [p, methods] of Object.entries(routes))
    for (const m of methods) {
      checked++;
      if (!openapi.paths?.[p]?.[m]) fail(`openapi.json: no ${m.toUpperCase()} ${p}`);
    }
  // The component schemas, compiled as one 2020-12 schema (OpenAPI 3.1's dialect).
  if (openapi.components?.schemas && /^3\.1\./.test(openapi.openapi)) {
    const oa = new Ajv2020({ allErrors: true, strict: false });
    oa.addSchema({ $id: 'openapi', components: openapi.components });
    const component = (name) => oa.getSchema(`openapi#/components/schemas/${name}`);
    const edit = component('Edit');
    if (!edit) {
      fail('openapi.json: no components.schemas.Edit');
    } else {
      const editSchema = validator('edit.schema.json');
      const examples = [];
      for (const dir of ['valid', 'invalid'])
        for (const f of listJson(path.join(editsDir, dir))) {
          try { examples.push([`${dir}/${f}`, readJson(path.join(editsDir, dir, f))]); } catch { /* not JSON */ }
        }
      for (const [name, doc] of examples) {
        checked++;
        const a = editSchema(doc), b = edit(doc);
        if (a !== b) fail(`openapi.json Edit ${b ? 'accepts' : 'rejects'} edits/${name}, edit.schema.json ${a ? 'accepts' : 'rejects'} it`);
      }
    }
    const checks = [['Mapping', 'mapping/triangle_similarity.json']];
    for (const f of listJson(path.join(wsDir, 'server'))) {
      const doc = readJson(path.join(wsDir, 'server', f));
      if (doc.op === 'hello') {
        const { op, session, ...description } = doc;
        checks.push(['SessionDescription', description, `ws/server/${f} without op and session`]);
      }
    }
    for (const [name, example, label] of checks) {
      const v = component(name);
      const doc = typeof example === 'string' ? readJson(path.join(protocolDir, 'examples', example)) : example;
      if (!v) { fail(`openapi.json: no components.schemas.${name}`); continue; }
      checkValid(v, doc, `${label || example} against openapi.json ${name}`);
    }
    console.log(`openapi.json: ${refs} $refs resolved`);
  }
}

console.log(`${checked - failures} passed, ${failures} failed`);
process.exit(failures ? 1 : 0);
