// Validate glTF files with the official Khronos glTF-Validator and print one JSON report per line.
// Usage: node validate.js FILE...   (external resources are read from beside each file)
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function report(file) {
  const data = new Uint8Array(fs.readFileSync(file));
  const dir = path.dirname(file);
  const result = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.resolve(dir, decodeURIComponent(uri)), (err, bytes) =>
          err ? reject(err.toString()) : resolve(new Uint8Array(bytes)));
      }),
  });
  const issues = result.issues.messages.map((m) => ({ code: m.code, severity: m.severity, pointer: m.pointer || '', message: m.message }));
  return { file, errors: result.issues.numErrors, warnings: result.issues.numWarnings, issues };
}

(async () => {
  for (const file of process.argv.slice(2)) {
    process.stdout.write(JSON.stringify(await report(file)) + '\n');
  }
})().catch((err) => { console.error(String(err)); process.exit(1); });
