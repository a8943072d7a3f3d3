// Validates glTF / GLB files with the Khronos glTF Validator (npm gltf-validator).
// Usage: node validate_gltf.mjs FILE...
// Prints one JSON object: {"validator": version, "files": [{file, errors, warnings, infos, hints,
// messages: [{code, severity, pointer|offset, message}]}]}, severities 0 error .. 3 hint.
// Exit status: 0 when no file has an error, 1 when some file has one, 2 for bad usage or an
// unreadable file or asset, 77 (skipped) when the validator is not installed: run
// `npm ci --prefix tests/export` (tools/test.sh does).
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const here = path.dirname(new URL(import.meta.url).pathname);
const require = createRequire(path.join(here, 'package.json'));
let validator;
try {
  validator = require('gltf-validator');
} catch (e) {
  console.log('SKIP: gltf-validator is not installed (npm ci --prefix tests/export)');
  process.exit(77);
}

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node validate_gltf.mjs FILE...');
  process.exit(2);
}

const summary = { validator: validator.version(), files: [] };
let status = 0;
for (const file of files) {
  let report;
  try {
    const bytes = new Uint8Array(fs.readFileSync(file));
    report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 0,  // unlimited: a test wants to see every issue
      writeTimestamp: false,
      externalResourceFunction: (uri) =>
        Promise.resolve(new Uint8Array(fs.readFileSync(path.resolve(path.dirname(file), decodeURIComponent(uri))))),
    });
  } catch (e) {
    summary.files.push({ file, failure: String(e) });
    status = 2;
    continue;
  }
  const issues = report.issues;
  summary.files.push({
    file,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    infos: issues.numInfos,
    hints: issues.numHints,
    messages: issues.messages.map((m) => ({ code: m.code, severity: m.severity, where: m.pointer ?? m.offset, message: m.message })),
  });
  if (issues.numErrors > 0 && status === 0) status = 1;
}
console.log(JSON.stringify(summary, null, 1));
process.exit(status);
