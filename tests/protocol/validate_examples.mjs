// Checks protocol/examples against protocol/schemas with the reference JSON Schema validator
// (ajv, draft 2020-12). Exit 77 (skipped) when ajv is not installed: tools/test.sh installs it.
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const protocolDir = process.argv[2];
const require = createRequire(path.join(path.dirname(new URL(import.meta.url).pathname), 'package.json'));
let Ajv2020;
try {
  Ajv2020 = require('ajv/dist/2020').default;
} catch (e) {
  console.log('SKIP: ajv is not installed (npm ci --prefix tests/protocol)');
  process.exit(77);
}
const ajv = new Ajv2020({ allErrors: true, strict: true });
const readJson = (p) => JSON.parse(fs.readFileSync(p, 'utf8'));
let failures = 0, checked = 0;

for (const [schemaFile, exampleDir] of [['constraints.schema.json', 'constraints'], ['mapping.schema.json', 'mapping']]) {
  const validate = ajv.compile(readJson(path.join(protocolDir, 'schemas', schemaFile)));
  const base = path.join(protocolDir, 'examples', exampleDir);
  const validDir = fs.existsSync(path.join(base, 'valid')) ? path.join(base, 'valid') : base;
  for (const f of fs.readdirSync(validDir).filter((f) => f.endsWith('.json'))) {
    checked++;
    if (!validate(readJson(path.join(validDir, f)))) {
      failures++;
      console.log(`FAIL ${exampleDir}/${f} should be valid:`, ajv.errorsText(validate.errors));
    }
  }
  const invalidDir = path.join(base, 'invalid');
  if (!fs.existsSync(invalidDir)) continue;
  const manifest = readJson(path.join(base, 'expected_errors.json')).cases;
  for (const f of fs.readdirSync(invalidDir).filter((f) => f.endsWith('.json'))) {
    const expect = manifest[f];
    if (!expect) { failures++; console.log(`FAIL ${f}: not in expected_errors.json`); continue; }
    if (expect.schema_rejects === null) continue;  // not JSON, or beyond what JSON Schema sees
    let doc;
    try { doc = readJson(path.join(invalidDir, f)); } catch { continue; }
    checked++;
    const ok = validate(doc);
    if (ok === expect.schema_rejects) {
      failures++;
      console.log(`FAIL ${exampleDir}/invalid/${f}: schema ${ok ? 'accepted' : 'rejected'} it, manifest says schema_rejects=${expect.schema_rejects}`);
    }
  }
}
console.log(`${checked - failures} passed, ${failures} failed`);
process.exit(failures ? 1 : 0);
