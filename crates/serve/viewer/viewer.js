// hava's live viewer: the head of `GET /head.glb` (52 ARKit-named morph targets) driven
// by the frames of a `hava serve` session (docs/serve.md) from the microphone or a
// dropped audio file, or playing back an offline `hava animate` GLB with its audio.
//
// Timing. Every frame of a session has a time (index / fps seconds into the audio we
// sent). Audio time 0 is the context time (`AudioContext`'s clock) of the first sample
// sent: for the microphone, when the worklet captured it; for a file, when its sending
// began (a file is sent in real time, 40 ms at a time, as if it were being captured).
// Frames come late by the server's look-ahead plus compute and transport, so they are
// buffered and shown at `audio start + playout delay + frame time`; a dropped file is
// played at `audio start + playout delay` too, so face and sound are in sync. The delay
// is the server's `lookahead_ms` plus a margin (`?margin_ms=`, default 150 ms). The
// latency readout is a frame's arrival minus its audio time (when its audio was
// captured), p50 / max over the last 5 s.
//
// Test hooks: `window.hava` (state, framesReceived, lastWeights, latency, trace, levels,
// startMicrophone(), startFile(src), stop(), playOffline(glb, audio), ...).

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const params = new URLSearchParams(location.search);
const token = params.get('token');
const marginS = Number(params.get('margin_ms') ?? 150) / 1000;
const askedFps = params.get('fps') ? Number(params.get('fps')) : undefined;
const CHUNK_S = 0.04; // a dropped file is sent 40 ms at a time
const LATENCY_WINDOW_S = 5;
const TRACE_LIMIT = 60 * 600; // frames kept for the test hooks (10 min at 60 fps)
// The weights `lastWeights` and `trace` report: the mouth's.
const MOUTH = ['jawOpen', 'mouthClose', 'mouthFunnel', 'mouthPucker', 'mouthSmileLeft',
  'mouthSmileRight', 'mouthStretchLeft', 'mouthStretchRight', 'mouthLowerDownLeft',
  'mouthLowerDownRight', 'mouthUpperUpLeft', 'mouthUpperUpRight', 'mouthRollLower',
  'mouthRollUpper', 'mouthPressLeft', 'mouthPressRight'];

const $ = (id) => document.getElementById(id);
const ui = {
  stage: $('stage'), mic: $('mic'), stop: $('stop'), file: $('file'), drop: $('drop'),
  glb: $('glb'), glbAudio: $('glbaudio'), player: $('player'), state: $('state'),
  frames: $('frames'), latency: $('latency'), lookahead: $('lookahead'), audio: $('audio'),
  message: $('message'), version: $('version'),
};

// ---- what a test can read ------------------------------------------------------------

const hava = {
  state: 'loading', // loading | idle | connecting | streaming | ending | ended | closed | error
  mode: null, // null | 'microphone' | 'file' | 'offline'
  headLoaded: false,
  morphTargets: [], // the shown head's target names, in index order
  meshes: 0, // meshes carrying morph targets
  framesReceived: 0,
  framesShown: 0,
  framesLate: 0, // arrived after their due time (audio start + time + delay)
  lastWeights: {}, // the mouth's weights of the frame shown last
  lastPose: null, // its rotation vector
  // Frame arrival minus its audio time (p50, max over the last window_s), the server's
  // look-ahead, the playout delay, and how far the shown frame's time was behind the
  // audio time being heard when it was shown (p50, max over the window).
  latency: { p50_ms: null, max_ms: null, lookahead_ms: null, delay_ms: null, window_s: LATENCY_WINDOW_S,
    behind_p50_ms: null, behind_max_ms: null },
  ready: null, // the server's ready message
  end: null, // the server's end message
  error: null,
  closeCode: null,
  sampleRate: null, // the AudioContext's
  audioSeconds: 0, // audio sent in this session
  trace: [], // per received frame: {index, time, arrival (s after audio start), jawOpen, ...}
  shown: [], // per frame shown: [its time, jawOpen, audio time then]
  levels: [], // per sent chunk: [time (s), rms]
  offline: null, // {duration, time, jawOpen} while playing back a GLB
  messages: [], // errors and notes, newest last
  renderFps: null, // frames drawn per second (software rendering in headless is slow)
  startMicrophone, startFile, stop, playOffline,
};
window.hava = hava;

function setState(state, message) {
  hava.state = state;
  ui.state.textContent = state;
  if (message !== undefined) note(message);
  const live = state === 'connecting' || state === 'streaming' || state === 'ending';
  ui.mic.disabled = live || !hava.headLoaded;
  ui.mic.classList.toggle('active', live && hava.mode === 'microphone');
  ui.stop.disabled = !live;
}

function note(message) {
  ui.message.textContent = message || '';
  if (message) hava.messages.push(message);
}

// ---- the scene -------------------------------------------------------------------------

// `?aa=0`: no multisampling (software rendering, e.g. headless Chromium, is much faster).
const renderer = new THREE.WebGLRenderer({ antialias: params.get('aa') !== '0', preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
ui.stage.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x1c2029);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.2));
const key = new THREE.DirectionalLight(0xffffff, 2.2);
key.position.set(0.4, 0.6, 1.0);
scene.add(key);
const fill = new THREE.DirectionalLight(0xbfd0ff, 0.7);
fill.position.set(-0.8, 0.1, 0.6);
scene.add(fill);
const camera = new THREE.PerspectiveCamera(28, 1, 0.01, 100);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;

function resize() {
  const w = ui.stage.clientWidth || 640;
  const h = ui.stage.clientHeight || 480;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// A loaded head: its root, the meshes with morph targets, and the node the pose turns.
// hava's GLBs put the head under a node `head_pivot` placed at the pose pivot (its child
// `head` is translated back), so rotating `head_pivot` turns the head about the neck:
// world = c + R(p) (local - c). A GLB without it is wrapped in a pivot guessed from its
// bounds (the middle of the bottom quarter).
function prepareHead(gltf) {
  const root = gltf.scene;
  root.updateMatrixWorld(true);
  let pivot = root.getObjectByName('head_pivot');
  if (!pivot) {
    const box = new THREE.Box3().setFromObject(root);
    const c = box.getCenter(new THREE.Vector3());
    c.y = box.min.y + 0.25 * (box.max.y - box.min.y);
    pivot = new THREE.Group();
    pivot.name = 'head_pivot';
    pivot.position.copy(c);
    const inner = new THREE.Group();
    inner.position.copy(c).negate();
    inner.add(root);
    pivot.add(inner);
  }
  let top = pivot;
  while (top.parent) top = top.parent;
  const meshes = [];
  top.traverse((o) => {
    // hava's GLBs carry no normals (GLTFLoader then shades them flat): smooth ones.
    if (o.isMesh && o.material && o.material.flatShading) {
      if (!o.geometry.attributes.normal) o.geometry.computeVertexNormals();
      o.material.flatShading = false;
      o.material.needsUpdate = true;
    }
    if (o.isMesh && o.morphTargetDictionary && o.morphTargetInfluences) meshes.push(o);
  });
  const names = [];
  if (meshes.length) {
    const dict = meshes[0].morphTargetDictionary;
    for (const [name, i] of Object.entries(dict)) names[i] = name;
  }
  return { top, pivot, meshes, names, animations: gltf.animations, restQuaternion: pivot.quaternion.clone() };
}

function frameCamera(object) {
  const box = new THREE.Box3().setFromObject(object);
  const centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3());
  // The face: the upper part of the bounds, seen from the front (+z, glTF's forward).
  centre.y += size.y * 0.08;
  const radius = Math.max(size.x, size.y * 0.85) * 0.6;
  const distance = radius / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2));
  camera.near = distance / 50;
  camera.far = distance * 50;
  camera.position.set(centre.x, centre.y, centre.z + distance * 1.05);
  camera.updateProjectionMatrix();
  controls.target.copy(centre);
  controls.update();
}

let liveHead = null; // /head.glb
let offlineHead = null; // a dropped `hava animate` GLB
let shown = null;

function show(head) {
  if (shown === head) return;
  if (shown) scene.remove(shown.top);
  shown = head;
  if (head) scene.add(head.top);
}

// Sets the influences of every mesh of `head` from the 52 ARKit weights, by name.
function applyWeights(head, weights, names) {
  for (const mesh of head.meshes) {
    const dict = mesh.morphTargetDictionary;
    const influences = mesh.morphTargetInfluences;
    for (let a = 0; a < names.length && a < weights.length; a++) {
      const i = dict[names[a]];
      if (i !== undefined) influences[i] = weights[a];
    }
  }
}

// The pose's rotation vector (radians; axis * angle) as the head_pivot node's rotation.
// Convention (crates/pose `Rotation::from_rotvec`, crates/export's GLB `head_pivot`
// rotation keys): x y z are in the head mesh's own frame, glTF's axes (x to the head's
// left = the viewer's right, y up, z forward out of the face), and the rotation is
// applied to the mesh about the pivot: v' = c + R(p) (v - c), q = (sin(|p|/2) p/|p|,
// cos(|p|/2)). That is exactly three.js's setFromAxisAngle on the pivot node.
const axis = new THREE.Vector3();
const poseQuaternion = new THREE.Quaternion();
function applyPose(head, pose) {
  const angle = Math.hypot(pose[0], pose[1], pose[2]);
  if (angle < 1e-12) poseQuaternion.identity();
  else poseQuaternion.setFromAxisAngle(axis.set(pose[0] / angle, pose[1] / angle, pose[2] / angle), angle);
  head.pivot.quaternion.copy(head.restQuaternion).multiply(poseQuaternion);
}

async function loadHead() {
  try {
    const gltf = await new GLTFLoader().loadAsync('/head.glb');
    liveHead = prepareHead(gltf);
    hava.morphTargets = liveHead.names;
    hava.meshes = liveHead.meshes.length;
    show(liveHead);
    frameCamera(liveHead.top);
    hava.headLoaded = true;
    setState('idle', liveHead.meshes.length ? '' : 'the head has no morph targets');
  } catch (e) {
    hava.error = `cannot load /head.glb: ${e && e.message || e}`;
    setState('error', hava.error);
  }
}

// ---- audio -----------------------------------------------------------------------------

let ctx = null;
async function audioContext() {
  if (!ctx) {
    ctx = new AudioContext({ latencyHint: 'interactive' });
    hava.sampleRate = ctx.sampleRate;
    await ctx.audioWorklet.addModule('/viewer/worklet.js');
  }
  if (ctx.state !== 'running') await ctx.resume();
  return ctx;
}

// Wall time (seconds since the epoch, high resolution): the same in the page and in its
// worker, which stamps the frames' arrival.
const wallNow = () => (performance.timeOrigin + performance.now()) / 1000;

// The audio clock (the AudioContext's time) against wall time: the context's time steps
// once per rendered buffer, always a little behind, so the offset estimate is the largest
// of the recent `currentTime - wallNow()` samples.
const offsets = [];
let clockOffset = null;
function sampleClock() {
  if (!ctx) return;
  offsets.push(ctx.currentTime - wallNow());
  if (offsets.length > 240) offsets.shift();
  clockOffset = Math.max(...offsets);
}
const audioAt = (wall) => wall + clockOffset; // the context time of a wall time
function audioNow() {
  sampleClock();
  return audioAt(wallNow());
}

// ---- the live session ----------------------------------------------------------------

// The WebSocket lives in a worker, so that the frames' arrival is stamped when they
// arrive and the audio leaves when it is due, however long the page takes to render
// (software rendering in headless Chromium can take 100 ms a frame). The microphone's
// worklet posts its chunks straight to the worker through a MessageChannel.
function sessionWorker() {
  let ws = null;
  let sent = 0;
  let rate = 0;
  let ready = false;
  let ended = false;
  let timer = null;
  let started = false;
  let pending = [];
  let endWhenReady = false;
  const wall = () => (performance.timeOrigin + performance.now()) / 1000;
  const post = (m, transfer) => postMessage(m, transfer || []);
  const rms = (x) => {
    let s = 0;
    for (let i = 0; i < x.length; i++) s += x[i] * x[i];
    return x.length ? Math.sqrt(s / x.length) : 0;
  };
  function send(samples) {
    if (!ws || ws.readyState !== 1 || !ready || ended) return;
    ws.send(samples);
    post({ type: 'sent', at: sent / rate, rms: rms(samples), seconds: (sent + samples.length) / rate });
    sent += samples.length;
  }
  function end() {
    if (ended) return;
    ended = true;
    if (timer) clearInterval(timer);
    if (ws && ws.readyState === 1) ws.send(JSON.stringify({ type: 'end' }));
    post({ type: 'ending' });
  }
  onmessage = (e) => {
    const m = e.data;
    if (m.type === 'connect') {
      rate = m.header.sample_rate;
      ws = new WebSocket(m.url);
      ws.binaryType = 'arraybuffer';
      ws.onopen = () => ws.send(JSON.stringify(m.header));
      ws.onmessage = (ev) => {
        const arrival = wall();
        if (typeof ev.data !== 'string') return; // JSON frames were asked for
        let msg;
        try { msg = JSON.parse(ev.data); } catch { return; }
        post({ type: 'server', msg, arrival });
        if (msg.type === 'ready') {
          ready = true;
          for (const samples of pending) send(samples);
          pending = [];
          if (endWhenReady) end();
        }
      };
      ws.onclose = (ev) => {
        if (timer) clearInterval(timer);
        post({ type: 'close', code: ev.code, reason: ev.reason });
      };
    } else if (m.type === 'capture') {
      // The worklet's chunks: {samples, frame} then {done} once it has stopped. Audio
      // time 0 is the first captured sample; until the server is ready the chunks wait.
      m.port.onmessage = (ev) => {
        if (ev.data.done) {
          if (ready) end();
          else endWhenReady = true;
          return;
        }
        if (ended) return;
        if (!started) {
          started = true;
          post({ type: 'start', frame: ev.data.frame });
        }
        if (ready) send(ev.data.samples);
        else if (pending.length < 1500) pending.push(ev.data.samples); // 30 s at most
      };
    } else if (m.type === 'file') {
      // Sends `samples` in real time from wall time `start`, `chunk` samples at a time,
      // each once its audio has "happened" (as a capture would), then `end`.
      const { samples, start, chunk } = m;
      timer = setInterval(() => {
        const due = Math.floor((wall() - start) * rate);
        while (sent < samples.length && sent + chunk <= due) send(samples.slice(sent, sent + chunk));
        if (sent < samples.length && due >= samples.length) send(samples.slice(sent));
        if (sent >= samples.length) end();
      }, 10);
    } else if (m.type === 'end') {
      end();
    } else if (m.type === 'close') {
      if (timer) clearInterval(timer);
      if (ws) ws.close();
    }
  };
}
const workerUrl = URL.createObjectURL(new Blob([`(${sessionWorker.toString()})();`], { type: 'text/javascript' }));

// The current session: {worker, mode, sampleRate, audioStart (context time of audio
// time 0), delay, queue of frames to show, ...}.
let session = null;

function infoUrl() {
  return `/info${token ? `?token=${encodeURIComponent(token)}` : ''}`;
}

function wsUrl() {
  const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${scheme}//${location.host}/ws${token ? `?token=${encodeURIComponent(token)}` : ''}`;
}

function resetSessionHooks(mode) {
  hava.mode = mode;
  hava.framesReceived = 0;
  hava.framesShown = 0;
  hava.framesLate = 0;
  hava.ready = null;
  hava.end = null;
  hava.error = null;
  hava.closeCode = null;
  hava.audioSeconds = 0;
  hava.trace = [];
  hava.shown = [];
  hava.levels = [];
  hava.latency = { p50_ms: null, max_ms: null, lookahead_ms: null, delay_ms: null, window_s: LATENCY_WINDOW_S,
    behind_p50_ms: null, behind_max_ms: null };
}

// Starts a session's worker and resolves with the session once the server is ready.
// `setup(session)` runs as soon as the worker exists (the microphone's capture starts
// then, so nothing said while the connection opens is lost).
function connect(mode, sampleRate, setup) {
  stop();
  if (session) session.worker.terminate();
  show(liveHead);
  resetSessionHooks(mode);
  setState('connecting', '');
  return new Promise((resolve, reject) => {
    const worker = new Worker(workerUrl);
    const s = {
      worker, mode, sampleRate, ready: false, audioStart: null, delay: marginS,
      queue: [], arrivals: [], behind: [], onStop: null, names: [], done: false, closed: false,
    };
    session = s;
    const header = { type: 'start', sample_rate: sampleRate, format: 'f32le',
      outputs: ['arkit', 'pose'], encoding: 'json' };
    if (askedFps) header.fps = askedFps;
    worker.onmessage = (e) => {
      if (session !== s) return;
      const m = e.data;
      if (m.type === 'server') onServer(s, m.msg, m.arrival, resolve, reject);
      else if (m.type === 'start') s.audioStart = m.frame / sampleRate;
      else if (m.type === 'sent') {
        hava.levels.push([m.at, m.rms]);
        hava.audioSeconds = m.seconds;
      } else if (m.type === 'ending') {
        if (hava.state === 'streaming') setState('ending');
      } else if (m.type === 'close') {
        s.closed = true;
        hava.closeCode = m.code;
        release(s);
        if (!s.ready) {
          // Refused before the session began: say why when /info can tell (a token).
          fetch(infoUrl())
            .then((r) => (r.status === 401
              ? 'the server needs a token: open the page with ?token=T'
              : `connection closed (${m.code})`))
            .catch(() => 'the server cannot be reached')
            .then((why) => reject(new Error(why)));
        } else if (hava.state !== 'ended' && hava.state !== 'error') {
          setState('closed', `connection closed (${m.code}${m.reason ? `: ${m.reason}` : ''})`);
        }
      }
    };
    worker.postMessage({ type: 'connect', url: wsUrl(), header });
    if (setup) setup(s);
  });
}

function onServer(s, m, arrival, resolve, reject) {
  if (m.type === 'ready') {
    s.ready = true;
    s.names = m.arkit_names || liveHead.names;
    s.delay = (m.lookahead_ms || 0) / 1000 + marginS;
    hava.ready = m;
    hava.latency.lookahead_ms = m.lookahead_ms;
    hava.latency.delay_ms = Math.round(s.delay * 1000);
    ui.lookahead.textContent = `${Math.round(m.lookahead_ms)} ms (shown ${Math.round(s.delay * 1000)} ms after the audio)`;
    setState('streaming');
    resolve(s);
  } else if (m.type === 'frame') {
    onFrame(s, m, arrival);
  } else if (m.type === 'end') {
    hava.end = m;
    s.done = true;
    setState('ended', `${m.frames} frames for ${Number(m.audio_seconds).toFixed(2)} s of audio; server lag at most ${Math.round(m.max_lag_ms)} ms`);
  } else if (m.type === 'error') {
    hava.error = m.message;
    setState('error', `server: ${m.message}`);
    reject(new Error(m.message));
  }
}

function onFrame(s, m, arrivalWall) {
  sampleClock();
  // Seconds after audio time 0 (the audio clock); the audio start is known from the first
  // chunk sent, before any frame can come.
  const arrival = s.audioStart === null ? 0 : audioAt(arrivalWall) - s.audioStart;
  const frame = { index: m.index, time: m.time, arkit: m.arkit || [], pose: m.pose || null, arrival };
  s.queue.push(frame);
  hava.framesReceived++;
  // Late: it arrived after its due time (it is shown at once instead, behind the sound).
  if (arrival > m.time + s.delay) hava.framesLate++;
  s.arrivals.push([arrival, arrival - m.time]);
  while (s.arrivals.length && s.arrivals[0][0] < arrival - LATENCY_WINDOW_S) s.arrivals.shift();
  if (hava.trace.length < TRACE_LIMIT) {
    const row = { index: m.index, time: m.time, arrival };
    for (const name of MOUTH) {
      const a = s.names.indexOf(name);
      if (a >= 0) row[name] = frame.arkit[a];
    }
    if (frame.pose) row.pose = frame.pose;
    hava.trace.push(row);
  }
}

// Frees what a session captured or played (once).
function release(s) {
  if (s.onStop) {
    const f = s.onStop;
    s.onStop = null;
    f();
  }
}

// Microphone -> AudioWorklet -> (MessageChannel) -> the worker's WebSocket.
async function startMicrophone() {
  let stream = null;
  try {
    const audio = await audioContext();
    stream = await navigator.mediaDevices.getUserMedia({
      audio: { channelCount: 1, echoCancellation: false, noiseSuppression: false, autoGainControl: false },
    });
    const source = audio.createMediaStreamSource(stream);
    const node = new AudioWorkletNode(audio, 'hava-capture', {
      numberOfInputs: 1, numberOfOutputs: 1, outputChannelCount: [1],
      processorOptions: { chunkFrames: Math.round(audio.sampleRate * 0.02) },
    });
    const mute = audio.createGain();
    mute.gain.value = 0;
    const tracks = stream.getTracks();
    const s = await connect('microphone', audio.sampleRate, (s) => {
      const channel = new MessageChannel();
      node.port.postMessage({ port: channel.port1 }, [channel.port1]);
      s.worker.postMessage({ type: 'capture', port: channel.port2 }, [channel.port2]);
      source.connect(node).connect(mute).connect(audio.destination);
      s.onStop = () => {
        // The worklet sends what it holds, then `done`: the worker then sends `end`.
        node.port.postMessage('stop');
        source.disconnect();
        setTimeout(() => { node.disconnect(); mute.disconnect(); }, 200);
        for (const track of tracks) track.stop();
      };
    });
    ui.audio.textContent = `microphone at ${audio.sampleRate} Hz`;
    return s;
  } catch (e) {
    if (session) release(session);
    if (stream) for (const track of stream.getTracks()) track.stop();
    fail(`microphone: ${e && e.message || e}`);
    return null;
  }
}

// Streams an audio file (a File/Blob, an ArrayBuffer or a URL) in real time while
// playing it `delay` later, so the face shown matches what is heard.
async function startFile(src) {
  try {
    const audio = await audioContext();
    let bytes;
    if (src instanceof ArrayBuffer) bytes = src;
    else if (src instanceof Blob) bytes = await src.arrayBuffer();
    else bytes = await (await fetch(src)).arrayBuffer();
    const buffer = await audio.decodeAudioData(bytes);
    const mono = new Float32Array(buffer.length);
    for (let c = 0; c < buffer.numberOfChannels; c++) {
      const data = buffer.getChannelData(c);
      for (let i = 0; i < data.length; i++) mono[i] += data[i] / buffer.numberOfChannels;
    }
    const s = await connect('file', audio.sampleRate);
    const startWall = wallNow() + 0.05;
    sampleClock();
    s.audioStart = audioAt(startWall);
    const player = audio.createBufferSource();
    player.buffer = buffer;
    player.connect(audio.destination);
    player.start(s.audioStart + s.delay);
    s.worker.postMessage({ type: 'file', samples: mono, start: startWall,
      chunk: Math.round(audio.sampleRate * CHUNK_S) }, [mono.buffer]);
    ui.audio.textContent = `${buffer.duration.toFixed(2)} s at ${audio.sampleRate} Hz`;
    s.onStop = () => {
      try { player.stop(); } catch { /* not started */ }
      player.disconnect();
    };
    return s;
  } catch (e) {
    fail(`file: ${e && e.message || e}`);
    return null;
  }
}

function fail(message) {
  hava.error = message;
  setState('error', message);
}

// Ends the live session (the rest of the audio, then `end`: the server sends the
// remaining frames, its end message and closes) or the offline playback.
function stop() {
  if (hava.mode === 'offline') {
    ui.player.pause();
    hava.mode = null;
    show(liveHead);
  }
  const s = session;
  if (!s || s.closed || s.done) return;
  if (s.mode === 'microphone' && s.onStop) {
    release(s); // the worklet sends its last chunk and `done`: the worker then ends
    setTimeout(() => s.worker.postMessage({ type: 'end' }), 1000); // (should it not)
  } else {
    release(s);
    s.worker.postMessage({ type: 'end' });
  }
}

// ---- offline playback of a `hava animate` GLB -----------------------------------------

let mixer = null;
let offlineClip = null;
let offlineUrls = [];

// `glb`, `audio`: File/Blob or URL (audio optional: without it the clip plays on its own).
async function playOffline(glb, audio) {
  try {
    stop();
    if (session) {
      session.worker.postMessage({ type: 'close' });
      session = null;
    }
    for (const u of offlineUrls) URL.revokeObjectURL(u);
    offlineUrls = [];
    const url = (x) => {
      if (typeof x === 'string') return x;
      const u = URL.createObjectURL(x);
      offlineUrls.push(u);
      return u;
    };
    const gltf = await new GLTFLoader().loadAsync(url(glb));
    if (!gltf.animations.length) throw new Error('the GLB has no animation');
    offlineHead = prepareHead(gltf);
    mixer = new THREE.AnimationMixer(offlineHead.top);
    offlineClip = gltf.animations[0];
    const action = mixer.clipAction(offlineClip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
    mixer.setTime(0);
    show(offlineHead);
    hava.mode = 'offline';
    hava.offline = { duration: offlineClip.duration, time: 0, jawOpen: 0, jawOpenMax: 0, clock: audio ? 'audio' : 'wall' };
    offlineStart = performance.now() / 1000;
    if (audio) {
      ui.player.src = url(audio);
      ui.player.currentTime = 0;
      await ui.player.play().catch((e) => note(`press play on the audio (${e.message})`));
    } else {
      ui.player.removeAttribute('src');
    }
    setState('idle', `playing ${offlineClip.name || 'the animation'} (${offlineClip.duration.toFixed(2)} s)`);
    return hava.offline;
  } catch (e) {
    fail(`offline playback: ${e && e.message || e}`);
    return null;
  }
}
let offlineStart = 0;

function stepOffline() {
  if (!mixer || hava.mode !== 'offline') return;
  // The audio element is the clock; without audio, the wall clock.
  const t = hava.offline.clock === 'audio' ? ui.player.currentTime
    : (performance.now() / 1000 - offlineStart) % Math.max(offlineClip.duration, 1e-3);
  mixer.setTime(Math.min(t, offlineClip.duration));
  hava.offline.time = t;
  const mesh = offlineHead.meshes[0];
  const i = mesh && mesh.morphTargetDictionary.jawOpen;
  if (i !== undefined) {
    hava.offline.jawOpen = mesh.morphTargetInfluences[i];
    hava.offline.jawOpenMax = Math.max(hava.offline.jawOpenMax, hava.offline.jawOpen);
  }
}

// ---- showing frames at their audio's time ---------------------------------------------

function stepLive() {
  const s = session;
  if (!s || s.audioStart === null || !liveHead) return;
  const outputLatency = ctx ? (ctx.outputLatency || 0) + (ctx.baseLatency || 0) : 0;
  // The audio time now being heard (file) or captured `delay` ago (microphone).
  const due = audioNow() - s.audioStart - s.delay - (s.mode === 'file' ? outputLatency : 0);
  let frame = null;
  while (s.queue.length && s.queue[0].time <= due) frame = s.queue.shift();
  if (frame) {
    hava.framesShown++;
    s.behind.push([due, due - frame.time]);
    while (s.behind.length && s.behind[0][0] < due - LATENCY_WINDOW_S) s.behind.shift();
    applyWeights(liveHead, frame.arkit, s.names);
    if (frame.pose) {
      applyPose(liveHead, frame.pose);
      hava.lastPose = frame.pose;
    }
    const w = {};
    for (const name of MOUTH) {
      const a = s.names.indexOf(name);
      if (a >= 0) w[name] = frame.arkit[a];
    }
    w.time = frame.time;
    hava.lastWeights = w;
    if (hava.shown.length < TRACE_LIMIT) hava.shown.push([frame.time, w.jawOpen, due]);
  }
}

let lastReadout = 0;
let drawn = 0;
let drawnSince = performance.now();
function readout() {
  const now = performance.now();
  drawn++;
  if (now - drawnSince > 2000) {
    hava.renderFps = Math.round(drawn * 10000 / (now - drawnSince)) / 10;
    drawn = 0;
    drawnSince = now;
  }
  if (now - lastReadout < 250) return;
  lastReadout = now;
  ui.frames.textContent = `${hava.framesReceived} received, ${hava.framesShown} shown${hava.framesLate ? `, ${hava.framesLate} late` : ''}`;
  const s = session;
  if (s && s.arrivals.length) {
    const sorted = s.arrivals.map((a) => a[1]).sort((a, b) => a - b);
    hava.latency.p50_ms = Math.round(sorted[Math.floor(sorted.length / 2)] * 1000);
    hava.latency.max_ms = Math.round(sorted[sorted.length - 1] * 1000);
    ui.latency.textContent = `p50 ${hava.latency.p50_ms} ms, max ${hava.latency.max_ms} ms (last ${LATENCY_WINDOW_S} s)`;
  }
  if (s && s.behind.length) {
    const sorted = s.behind.map((a) => a[1]).sort((a, b) => a - b);
    hava.latency.behind_p50_ms = Math.round(sorted[Math.floor(sorted.length / 2)] * 1000);
    hava.latency.behind_max_ms = Math.round(sorted[sorted.length - 1] * 1000);
  }
  if (s && s.mode === 'microphone') ui.audio.textContent = `${hava.audioSeconds.toFixed(1)} s at ${s.sampleRate} Hz`;
}

renderer.setAnimationLoop(() => {
  stepLive();
  stepOffline();
  readout();
  controls.update();
  renderer.render(scene, camera);
});

// ---- the controls ----------------------------------------------------------------------

ui.mic.addEventListener('click', () => startMicrophone());
ui.stop.addEventListener('click', () => stop());
ui.file.addEventListener('change', () => {
  if (ui.file.files[0]) startFile(ui.file.files[0]);
});
for (const type of ['dragenter', 'dragover']) {
  ui.drop.addEventListener(type, (e) => { e.preventDefault(); ui.drop.classList.add('over'); });
}
ui.drop.addEventListener('dragleave', () => ui.drop.classList.remove('over'));
ui.drop.addEventListener('drop', (e) => {
  e.preventDefault();
  ui.drop.classList.remove('over');
  const file = e.dataTransfer.files[0];
  if (file) startFile(file);
});
// Dropping anywhere else must not navigate away from the page.
window.addEventListener('dragover', (e) => e.preventDefault());
window.addEventListener('drop', (e) => e.preventDefault());
const offlineInputs = () => {
  const glb = ui.glb.files[0];
  if (glb) playOffline(glb, ui.glbAudio.files[0] || null);
};
ui.glb.addEventListener('change', offlineInputs);
ui.glbAudio.addEventListener('change', offlineInputs);

fetch(infoUrl())
  .then((r) => (r.ok ? r.json() : null))
  .then((info) => {
    if (!info) return;
    hava.info = info;
    ui.version.textContent = [info.version, info.model].filter(Boolean).join(' · ');
    if (info.lookahead_ms !== undefined) ui.lookahead.textContent = `${Math.round(info.lookahead_ms)} ms`;
  })
  .catch(() => {});

loadHead();
