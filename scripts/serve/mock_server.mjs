// A stand-in for `hava serve` to develop and check the viewer page without the Rust
// server: the same HTTP paths and WebSocket protocol (docs/serve.md), JSON frames only,
// but the "animation" is made up: jawOpen follows the loudness of the audio received
// (20 ms around the frame's time), the head nods a little. Not a model of anything.
//
//   node scripts/serve/mock_server.mjs HEAD.glb [--bind 127.0.0.1:0] [--lookahead-ms 100]
//
// HEAD.glb: a GLB with the 52 ARKit-named morph targets (e.g. a `hava animate` output);
// its `extras.targetNames` give the frames' weight order. Prints `listening on
// http://ADDR/`. Tools as scripts/serve/browser_test.mjs (HAVA_BROWSER_TOOLS: three, ws).

import { createServer } from 'node:http';
import { createRequire } from 'node:module';
import { existsSync, readFileSync } from 'node:fs';
import { dirname, extname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const prefix = process.env.HAVA_BROWSER_TOOLS || '/opt/hava-tools';
const three = join(prefix, 'node_modules', 'three');
const require = createRequire(join(prefix, 'package.json'));
const args = process.argv.slice(2);
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 ? args.splice(i, 2)[1] : fallback;
};
const bind = option('--bind', '127.0.0.1:0');
const lookaheadMs = Number(option('--lookahead-ms', '100'));
const head = args[0] && resolve(args[0]);
if (!head || !existsSync(head) || !existsSync(three)) {
  console.error('mock_server: usage: mock_server.mjs HEAD.glb (and three under HAVA_BROWSER_TOOLS)');
  process.exit(2);
}
const { WebSocketServer } = require('ws');
const viewer = join(dirname(fileURLToPath(import.meta.url)), '../../crates/serve/viewer');

const glb = readFileSync(head);
const jsonLength = glb.readUInt32LE(12);
const gltf = JSON.parse(glb.subarray(20, 20 + jsonLength).toString());
const names = gltf.meshes[0].extras.targetNames;
const jaw = names.indexOf('jawOpen');
const fps = 60;

const types = { '.js': 'text/javascript', '.mjs': 'text/javascript', '.html': 'text/html',
  '.css': 'text/css', '.glb': 'model/gltf-binary', '.json': 'application/json' };
const server = createServer((req, res) => {
  const url = decodeURIComponent(req.url.split('?')[0]);
  let path = null;
  if (url === '/') path = join(viewer, 'index.html');
  else if (url.startsWith('/viewer/')) path = join(viewer, url.slice(8));
  else if (url.startsWith('/three/')) path = join(three, url.slice(7));
  else if (url === '/head.glb') path = head;
  else if (url === '/info') {
    res.writeHead(200, { 'content-type': 'application/json' });
    res.end(JSON.stringify({ fps, sample_rate: 16000, lookahead_ms: lookaheadMs, arkit_names: names,
      vertex_count: 468, model: 'mock', version: 'mock' }));
    return;
  }
  if (!path || path.includes('..') || !existsSync(path)) {
    res.writeHead(404).end();
    return;
  }
  res.writeHead(200, { 'content-type': types[extname(path)] || 'application/octet-stream' });
  res.end(readFileSync(path));
});

let sessions = 0;
const wss = new WebSocketServer({ server, path: '/ws' });
wss.on('connection', (ws) => {
  let header = null;
  let samples = [];
  let sent = 0;
  const session = ++sessions;
  const frameFor = (i) => {
    const t = i / fps;
    const centre = Math.round(t * header.sample_rate);
    const half = Math.round(0.01 * header.sample_rate);
    let s = 0;
    let n = 0;
    for (let k = Math.max(0, centre - half); k < Math.min(samples.length, centre + half); k++) {
      s += samples[k] * samples[k];
      n++;
    }
    const level = n ? Math.sqrt(s / n) : 0;
    const arkit = new Array(names.length).fill(0);
    arkit[jaw] = Math.min(1, level * 6);
    return { type: 'frame', index: i, time: t, arkit, pose: [0.05 * Math.sin(t * 2), 0.08 * Math.sin(t), 0] };
  };
  const flush = (all) => {
    const heard = samples.length / header.sample_rate;
    while (all ? sent / fps <= heard : sent / fps + lookaheadMs / 1000 <= heard) {
      ws.send(JSON.stringify(frameFor(sent)));
      sent++;
    }
  };
  ws.on('message', (data, binary) => {
    if (!binary) {
      const m = JSON.parse(data.toString());
      if (m.type === 'start') {
        header = m;
        ws.send(JSON.stringify({ type: 'ready', session, fps, lookahead_ms: lookaheadMs,
          arkit_names: names, vertex_count: 468 }));
      } else if (m.type === 'end') {
        flush(true);
        ws.send(JSON.stringify({ type: 'end', frames: sent, audio_seconds: samples.length / header.sample_rate, max_lag_ms: lookaheadMs }));
        ws.close(1000);
      }
      return;
    }
    const f = new Float32Array(data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength));
    for (const x of f) samples.push(x);
    flush(false);
  });
});

const [host, port] = [bind.slice(0, bind.lastIndexOf(':')), Number(bind.slice(bind.lastIndexOf(':') + 1))];
server.listen(port, host, () => {
  console.log(`listening on http://${host}:${server.address().port}/`);
});
