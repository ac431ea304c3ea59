// Validate glTF/GLB files with the Khronos glTF-Validator (npm package gltf-validator).
// Usage: node validate_gltf.js FILE...  ->  one JSON line per file:
//   {"file", "errors", "warnings", "messages": [{"code", "severity", "pointer", "message"}]}
// External resources (.bin, images) are read relative to each file, as a viewer would.
"use strict";
const fs = require("fs");
const path = require("path");
const validator = require("gltf-validator");

async function report(file) {
  const data = new Uint8Array(fs.readFileSync(file));
  const result = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 1000,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.join(path.dirname(file), decodeURIComponent(uri)), (err, bytes) =>
          err ? reject(err.toString()) : resolve(new Uint8Array(bytes)));
      }),
  });
  const issues = result.issues;
  return {
    file,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    messages: issues.messages.map((m) => ({
      code: m.code, severity: m.severity, pointer: m.pointer || "", message: m.message,
    })),
  };
}

(async () => {
  for (const file of process.argv.slice(2)) {
    console.log(JSON.stringify(await report(file)));
  }
})().catch((err) => {
  console.error(String(err));
  process.exit(1);
});
