// Validates glTF / GLB files with the Khronos glTF validator (npm package `gltf-validator`).
//
//   node scripts/validate_gltf.mjs [--no-warnings] FILE...
//
// Prints each file's error / warning / info / hint counts and every error and warning
// message; exits 1 when a file has an error (or, with --no-warnings, a warning), 2 when the
// validator package cannot be found or a file cannot be read.
//
// The package is looked up outside the repository: HAVA_GLTF_VALIDATOR names either the
// package folder itself or an npm prefix holding node_modules/gltf-validator; the default
// prefix is /opt/hava-tools (install: npm install --prefix /opt/hava-tools gltf-validator).

import { createRequire } from 'node:module';
import { existsSync, readFileSync } from 'node:fs';
import { basename, join } from 'node:path';

const SEVERITY = ['error', 'warning', 'info', 'hint'];

function findValidator() {
  const base = process.env.HAVA_GLTF_VALIDATOR || '/opt/hava-tools';
  for (const dir of [base, join(base, 'node_modules', 'gltf-validator')]) {
    const manifest = join(dir, 'package.json');
    if (existsSync(manifest)) {
      const pkg = JSON.parse(readFileSync(manifest, 'utf8'));
      if (pkg.name === 'gltf-validator') return dir;
    }
  }
  return null;
}

const args = process.argv.slice(2);
const failOnWarnings = args.includes('--no-warnings');
const files = args.filter((a) => a !== '--no-warnings');
if (files.length === 0) {
  console.error('usage: node scripts/validate_gltf.mjs [--no-warnings] FILE...');
  process.exit(2);
}
const dir = findValidator();
if (!dir) {
  console.error(
    'gltf-validator not found (set HAVA_GLTF_VALIDATOR to its folder or npm prefix; ' +
      'default prefix /opt/hava-tools)',
  );
  process.exit(2);
}
const validator = createRequire(import.meta.url)(dir);

let failed = false;
for (const file of files) {
  let bytes;
  try {
    bytes = new Uint8Array(readFileSync(file));
  } catch (e) {
    console.error(`${file}: cannot read: ${e.message}`);
    process.exit(2);
  }
  const report = await validator.validateBytes(bytes, {
    uri: basename(file),
    maxIssues: 200,
    // A GLB from hava is self-contained; any external reference is a defect.
    externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri}`)),
  });
  const issues = report.issues;
  console.log(
    `${file}: ${issues.numErrors} errors, ${issues.numWarnings} warnings, ` +
      `${issues.numInfos} infos, ${issues.numHints} hints (gltf-validator ${report.validatorVersion})`,
  );
  for (const m of issues.messages) {
    const severity = SEVERITY[m.severity] ?? String(m.severity);
    console.log(`  ${severity} ${m.code} at ${m.pointer ?? '-'}: ${m.message}`);
  }
  if (issues.numErrors > 0 || (failOnWarnings && issues.numWarnings > 0)) failed = true;
}
process.exit(failed ? 1 : 0);
