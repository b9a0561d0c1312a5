// Validates one glTF/GLB file with the Khronos glTF-Validator (npm `gltf-validator`).
//
//   node tools/gltf-validator/validate.mjs file.glb
//
// Prints the validator's report as JSON on stdout (no timestamp, every issue) and a
// one-line summary on stderr. Exit status: 0 when the report has no errors (warnings,
// infos and hints are allowed), 1 when it has errors, 2 on bad usage or when the file
// cannot be read or parsed at all.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file || process.argv.length > 3) {
  console.error("usage: node validate.mjs FILE.glb|FILE.gltf");
  process.exit(2);
}

let bytes;
try {
  bytes = new Uint8Array(await readFile(file));
} catch (err) {
  console.error(`validate.mjs: cannot read ${file}: ${err.message}`);
  process.exit(2);
}

const dir = path.dirname(path.resolve(file));
let report;
try {
  report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0,
    writeTimestamp: false,
    externalResourceFunction: (uri) =>
      readFile(path.resolve(dir, decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
  });
} catch (err) {
  console.error(`validate.mjs: the validator could not process ${file}: ${err}`);
  process.exit(2);
}

console.log(JSON.stringify(report, null, 2));
const i = report.issues;
console.error(
  `validate.mjs: ${file}: ${i.numErrors} errors, ${i.numWarnings} warnings, ` +
    `${i.numInfos} infos, ${i.numHints} hints (validator ${report.validatorVersion})`,
);
process.exit(i.numErrors > 0 ? 1 : 0);
