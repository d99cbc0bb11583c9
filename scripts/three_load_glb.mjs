// Loads a GLB in three.js inside headless Chromium and reports what three.js sees.
//
//   node scripts/three_load_glb.mjs FILE.glb [SCREENSHOT.png]
//
// Prints one JSON object: the meshes with their morph target names
// (`morphTargetDictionary`), the animations with their tracks, and the morph influences of
// the head after playing the first animation to 1 s (so a test can see the weights move).
// With SCREENSHOT, a 512 x 512 front view of the scene is saved after playing.
//
// Tools are looked up outside the repository: HAVA_BROWSER_TOOLS is an npm prefix holding
// node_modules/three and node_modules/puppeteer-core (default /opt/hava-tools);
// HAVA_CHROMIUM the browser (default /usr/bin/chromium, Debian's package). Exit codes:
// 0 loaded, 1 three.js failed to load the file, 2 a tool is missing.

import { createServer } from 'node:http';
import { createRequire } from 'node:module';
import { existsSync, readFileSync } from 'node:fs';
import { extname, join, resolve } from 'node:path';

const prefix = process.env.HAVA_BROWSER_TOOLS || '/opt/hava-tools';
const chromium = process.env.HAVA_CHROMIUM || '/usr/bin/chromium';
const three = join(prefix, 'node_modules', 'three');
const puppeteerDir = join(prefix, 'node_modules', 'puppeteer-core');
for (const [what, path] of [['three', three], ['puppeteer-core', puppeteerDir], ['chromium', chromium]]) {
  if (!existsSync(path)) {
    console.error(`three_load_glb: ${what} not found at ${path}`);
    process.exit(2);
  }
}
const [glbArg, screenshot] = process.argv.slice(2);
if (!glbArg || !existsSync(glbArg)) {
  console.error(`three_load_glb: no such file: ${glbArg}`);
  process.exit(2);
}
const glb = resolve(glbArg);
const require = createRequire(join(prefix, 'package.json'));
const puppeteer = require('puppeteer-core');

const page = `<!doctype html><html><body style="margin:0">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js",
  "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
try {
  const gltf = await new GLTFLoader().loadAsync('/file.glb');
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isMesh) meshes.push(o); });
  const mixer = new THREE.AnimationMixer(gltf.scene);
  if (gltf.animations.length) mixer.clipAction(gltf.animations[0]).play();
  mixer.update(1.0);
  gltf.scene.updateMatrixWorld(true);
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setSize(512, 512);
  document.body.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x202530);
  scene.add(gltf.scene, new THREE.AmbientLight(0xffffff, 0.6));
  const light = new THREE.DirectionalLight(0xffffff, 2.0);
  light.position.set(0.3, 0.4, 1.0);
  scene.add(light);
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length();
  const camera = new THREE.PerspectiveCamera(30, 1, size / 100, size * 10);
  camera.position.set(centre.x, centre.y, centre.z + size * 1.6);
  camera.lookAt(centre);
  renderer.render(scene, camera);
  window.result = {
    meshes: meshes.map((m) => ({
      name: m.name,
      targets: m.morphTargetDictionary ? Object.keys(m.morphTargetDictionary).sort((a, b) =>
        m.morphTargetDictionary[a] - m.morphTargetDictionary[b]) : [],
      influences: m.morphTargetInfluences ? Array.from(m.morphTargetInfluences) : [],
      vertices: m.geometry.attributes.position.count,
    })),
    animations: gltf.animations.map((a) => ({ name: a.name, duration: a.duration,
      tracks: a.tracks.map((t) => t.name) })),
  };
} catch (e) {
  window.result = { error: String(e && e.stack || e) };
}
</script></body></html>`;

const types = { '.js': 'text/javascript', '.html': 'text/html', '.glb': 'model/gltf-binary' };
const server = createServer((req, res) => {
  const url = decodeURIComponent(req.url.split('?')[0]);
  let body = null;
  let path = '';
  if (url === '/') body = page;
  else if (url === '/file.glb') path = glb;
  else if (url.startsWith('/three/')) path = join(three, url.slice('/three/'.length));
  if (body === null && (!path || !existsSync(path))) {
    res.writeHead(404).end();
    return;
  }
  res.writeHead(200, { 'content-type': types[extname(path) || '.html'] || 'application/octet-stream' });
  res.end(body ?? readFileSync(path));
});
await new Promise((ok) => server.listen(0, '127.0.0.1', ok));
const port = server.address().port;
const browser = await puppeteer.launch({
  executablePath: chromium,
  headless: true,
  args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader'],
});
let code = 0;
try {
  const tab = await browser.newPage();
  const logs = [];
  tab.on('pageerror', (e) => logs.push(String(e)));
  await tab.goto(`http://127.0.0.1:${port}/`);
  await tab.waitForFunction('window.result !== undefined', { timeout: 120000 });
  const result = await tab.evaluate('window.result');
  if (logs.length) result.page_errors = logs;
  if (result.error) code = 1;
  if (screenshot && !result.error) {
    await tab.screenshot({ path: screenshot, clip: { x: 0, y: 0, width: 512, height: 512 } });
  }
  console.log(JSON.stringify(result));
} finally {
  await browser.close();
  server.close();
}
process.exit(code);
