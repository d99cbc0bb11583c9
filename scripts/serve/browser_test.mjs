// The viewer of a running `hava serve` in a real browser: headless Chromium (Debian's)
// driven by puppeteer-core, its microphone a wav file.
//
//   node scripts/serve/browser_test.mjs URL MIC.wav OUT_DIR [--glb FILE.glb --glb-audio FILE.wav]
//                                       [--no-file] [--pause-margin S]
//
// URL: the server's page (e.g. http://127.0.0.1:8737/, with ?token=T when it needs one,
// ?margin_ms=M for a slow machine: the playout delay is the look-ahead plus M).
// MIC.wav: what the fake microphone says: speech, a pause of a second or more, speech,
// ending in digital silence (Chromium's fake device repeats its last buffer after the end
// of a `%noloop` file). OUT_DIR: screenshots (head.png, speaking.png) and result.json.
//
// Steps: open the page (the head of /head.glb loads: 52 morph targets); click
// "Microphone" and let the wav play; click "Stop" (the server sends the rest and its end
// message). Then, unless --no-file, stream MIC.wav through the page's file input (played
// while it is sent); with --glb, play that offline `hava animate` GLB with its audio. The
// checks: the page connected, frames arrived (as many as the audio's duration makes),
// the mouth's weights (their sum: the distance from ARKit's neutral face) moved while the
// speech played and were back near rest inside the pause (the pause's median under 0.55,
// its 10th percentile under 0.3 of the speech's median; the speech and the pause are
// found from the levels of the audio the page sent, so the fake device's start offset
// does not matter), the head pose arrived, the screenshot shows the head (enough pixels
// unlike the background), no page errors. Prints one JSON object; exit 0 when every
// check passes, 1 when one fails, 2 when a tool is missing.
//
// Tools as scripts/three_load_glb.mjs: HAVA_BROWSER_TOOLS is an npm prefix holding
// node_modules/puppeteer-core (default /opt/hava-tools), HAVA_CHROMIUM the browser
// (default /usr/bin/chromium).

import { createRequire } from 'node:module';
import { existsSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { inflateSync } from 'node:zlib';

const prefix = process.env.HAVA_BROWSER_TOOLS || '/opt/hava-tools';
const chromium = process.env.HAVA_CHROMIUM || '/usr/bin/chromium';
const puppeteerDir = join(prefix, 'node_modules', 'puppeteer-core');
for (const [what, path] of [['puppeteer-core', puppeteerDir], ['chromium', chromium]]) {
  if (!existsSync(path)) {
    console.error(`browser_test: ${what} not found at ${path}`);
    process.exit(2);
  }
}
const args = process.argv.slice(2);
const flag = (name) => {
  const i = args.indexOf(name);
  return i >= 0 ? (args.splice(i, 1), true) : false;
};
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 ? args.splice(i, 2)[1] : fallback;
};
const glb = option('--glb', null);
const glbAudio = option('--glb-audio', null);
const pauseMargin = Number(option('--pause-margin', '0.35'));
const noFile = flag('--no-file');
const [url, wavArg, outArg] = args;
if (!url || !wavArg || !outArg || !existsSync(wavArg) || (glb && !existsSync(glb))) {
  console.error('usage: browser_test.mjs URL MIC.wav OUT_DIR [--glb FILE.glb --glb-audio FILE.wav] [--no-file]');
  process.exit(2);
}
const wav = resolve(wavArg);
const out = resolve(outArg);
mkdirSync(out, { recursive: true });
const require = createRequire(join(prefix, 'package.json'));
const puppeteer = require('puppeteer-core');

// ---- small helpers ---------------------------------------------------------------------

function wavSeconds(path) {
  const b = readFileSync(path);
  let rate = 0;
  let blockAlign = 0;
  for (let at = 12; at + 8 <= b.length;) {
    const id = b.toString('ascii', at, at + 4);
    const size = b.readUInt32LE(at + 4);
    if (id === 'fmt ') {
      rate = b.readUInt32LE(at + 12);
      blockAlign = b.readUInt16LE(at + 20);
    } else if (id === 'data') {
      return Math.min(size, b.length - at - 8) / blockAlign / rate;
    }
    at += 8 + size + (size & 1);
  }
  throw new Error(`${path}: not a wav file`);
}

// Decodes an 8-bit RGB/RGBA, non-interlaced PNG (what Chromium's screenshots are).
function decodePng(bytes) {
  let at = 8;
  let width = 0;
  let height = 0;
  let channels = 0;
  const idat = [];
  while (at < bytes.length) {
    const len = bytes.readUInt32BE(at);
    const type = bytes.toString('ascii', at + 4, at + 8);
    const data = bytes.subarray(at + 8, at + 8 + len);
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      const depth = data[8];
      const colour = data[9];
      if (depth !== 8 || data[12] !== 0 || (colour !== 2 && colour !== 6)) {
        throw new Error(`unsupported PNG (depth ${depth}, colour type ${colour}, interlace ${data[12]})`);
      }
      channels = colour === 6 ? 4 : 3;
    } else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
    at += 12 + len;
  }
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const pixels = Buffer.alloc(height * stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= channels ? pixels[y * stride + x - channels] : 0;
      const b = y > 0 ? pixels[(y - 1) * stride + x] : 0;
      const c = x >= channels && y > 0 ? pixels[(y - 1) * stride + x - channels] : 0;
      let v = line[x];
      if (filter === 1) v += a;
      else if (filter === 2) v += b;
      else if (filter === 3) v += (a + b) >> 1;
      else if (filter === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a);
        const pb = Math.abs(p - b);
        const pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      pixels[y * stride + x] = v & 255;
    }
  }
  return { width, height, channels, pixels };
}

// The share of pixels that differ from the image's corner colour (the background).
function coverage(png) {
  const { width, height, channels, pixels } = decodePng(png);
  const bg = [pixels[0], pixels[1], pixels[2]];
  let differ = 0;
  for (let i = 0; i < width * height; i++) {
    const o = i * channels;
    const d = Math.abs(pixels[o] - bg[0]) + Math.abs(pixels[o + 1] - bg[1]) + Math.abs(pixels[o + 2] - bg[2]);
    if (d > 30) differ++;
  }
  return { width, height, background: bg, fraction: differ / (width * height) };
}

const quantile = (values, q) => {
  if (!values.length) return null;
  const s = [...values].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.max(0, Math.round(q * (s.length - 1))))];
};
const mean = (v) => (v.length ? v.reduce((a, b) => a + b, 0) / v.length : null);
const round = (x, d = 4) => (x === null || x === undefined || !Number.isFinite(x) ? x : Number(x.toFixed(d)));
// The mouth's weights (what the viewer's trace records).
const MOUTH = ['jawOpen', 'mouthClose', 'mouthFunnel', 'mouthPucker', 'mouthSmileLeft',
  'mouthSmileRight', 'mouthStretchLeft', 'mouthStretchRight', 'mouthLowerDownLeft',
  'mouthLowerDownRight', 'mouthUpperUpLeft', 'mouthUpperUpRight', 'mouthRollLower',
  'mouthRollUpper', 'mouthPressLeft', 'mouthPressRight'];
const sleep = (ms) => new Promise((ok) => setTimeout(ok, ms));

// Speech and the pause, from the levels of the audio the page sent ([time, rms] per chunk).
function segments(levels) {
  const rmsValues = levels.map((l) => l[1]);
  const loudLevel = 0.12 * (quantile(rmsValues, 0.95) || 0);
  const loud = levels.filter((l) => l[1] > loudLevel).map((l) => l[0]);
  if (loud.length < 2 || loudLevel <= 0) return { loudLevel, loud: [], pause: null };
  // The longest quiet run between the first and the last loud chunk.
  let pause = null;
  for (let i = 1; i < loud.length; i++) {
    const gap = loud[i] - loud[i - 1];
    if (!pause || gap > pause.end - pause.start) pause = { start: loud[i - 1] + 0.02, end: loud[i] };
  }
  return { loudLevel, loud, first: loud[0], last: loud[loud.length - 1] + 0.02, pause };
}

// ---- the run ----------------------------------------------------------------------------

const result = { url, wav, checks: {}, failures: [] };
const check = (name, ok, detail) => {
  result.checks[name] = { ok: !!ok, ...detail };
  if (!ok) result.failures.push(name);
};
const seconds = wavSeconds(wav);
result.wav_seconds = round(seconds, 3);

const browser = await puppeteer.launch({
  executablePath: chromium,
  headless: true,
  args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader', '--autoplay-policy=no-user-gesture-required',
    '--use-fake-ui-for-media-stream', '--use-fake-device-for-media-stream',
    // `%noloop`: play the file once (then the fake device repeats its last buffer, silence).
    `--use-file-for-fake-audio-capture=${wav}%noloop`],
});
let code = 0;
try {
  const tab = await browser.newPage();
  await tab.setViewport({ width: 1000, height: 640 });
  const pageErrors = [];
  const consoleErrors = [];
  tab.on('pageerror', (e) => pageErrors.push(String(e)));
  tab.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
  await tab.goto(url, { waitUntil: 'load' });
  await tab.waitForFunction('window.hava && window.hava.state !== "loading"', { timeout: 120000 });
  const loaded = await tab.evaluate(() => ({ state: hava.state, headLoaded: hava.headLoaded,
    targets: hava.morphTargets, meshes: hava.meshes, error: hava.error }));
  check('head_loaded', loaded.headLoaded && loaded.targets.length === 52 && loaded.targets.includes('jawOpen'),
    { targets: loaded.targets.length, meshes: loaded.meshes, error: loaded.error });
  if (!loaded.headLoaded) throw new Error(`the head did not load: ${loaded.error}`);
  await sleep(300);
  const stage = await tab.$('#stage');
  await stage.screenshot({ path: join(out, 'idle.png') });

  // -- the microphone --
  await tab.click('#mic');
  await tab.waitForFunction('["streaming", "error", "closed"].includes(hava.state)', { timeout: 60000 });
  const connected = await tab.evaluate(() => ({ state: hava.state, ready: hava.ready, error: hava.error,
    sampleRate: hava.sampleRate }));
  check('connected', connected.state === 'streaming' && connected.ready, connected);
  if (connected.state !== 'streaming') throw new Error(`not connected: ${JSON.stringify(connected)}`);
  // Let the whole wav play (its own clock: the audio the page sent).
  let spoke = false;
  const deadline = Date.now() + (seconds * 2 + 30) * 1000;
  for (;;) {
    const now = await tab.evaluate(() => ({ sent: hava.audioSeconds, state: hava.state,
      activation: Object.entries(hava.lastWeights).reduce((sum, [n, w]) => sum + (n === 'time' ? 0 : w), 0) }));
    // A screenshot of the head mid-speech (its mouth well away from neutral).
    if (!spoke && now.activation > 1.2) {
      spoke = true;
      await stage.screenshot({ path: join(out, 'speaking.png') });
    }
    if (now.sent >= seconds + 0.5 || now.state !== 'streaming' || Date.now() > deadline) break;
    await sleep(100);
  }
  const beforeStop = await tab.evaluate(() => ({ received: hava.framesReceived, sent: hava.audioSeconds,
    latency: { ...hava.latency } }));
  await tab.click('#stop');
  await tab.waitForFunction('["ended", "error", "closed"].includes(hava.state)', { timeout: 120000 });
  await sleep(500); // the last frames shown
  const mic = await tab.evaluate(() => ({ state: hava.state, end: hava.end, error: hava.error,
    closeCode: hava.closeCode, framesReceived: hava.framesReceived, framesShown: hava.framesShown,
    framesLate: hava.framesLate, audioSeconds: hava.audioSeconds, latency: hava.latency,
    trace: hava.trace, levels: hava.levels, shown: hava.shown, lastPose: hava.lastPose, ready: hava.ready }));
  const fps = mic.ready.fps || 60;
  result.microphone = {
    state: mic.state, end: mic.end, close_code: mic.closeCode, sample_rate: connected.sampleRate,
    audio_seconds: round(mic.audioSeconds, 3), frames_received: mic.framesReceived,
    frames_received_before_stop: beforeStop.received, frames_shown: mic.framesShown, frames_late: mic.framesLate,
    latency_while_streaming: beforeStop.latency, latency: mic.latency,
  };
  check('ended_cleanly', mic.state === 'ended' && mic.end && mic.end.frames === mic.framesReceived
    && mic.closeCode === 1000, { state: mic.state, end: mic.end, close_code: mic.closeCode, error: mic.error });
  const expected = Math.floor(mic.audioSeconds * fps);
  check('frames_arrived', mic.framesReceived >= expected - 2 && mic.framesReceived <= expected + 2
    && mic.trace.every((f, i) => f.index === i), { received: mic.framesReceived, expected });
  // Frames left while the audio was still arriving (not all at the end).
  check('frames_live', beforeStop.received >= 0.5 * beforeStop.sent * fps,
    { received_before_stop: beforeStop.received, audio_before_stop_s: round(beforeStop.sent, 3) });

  // Speech and pause, from the sent audio's levels.
  const seg = segments(mic.levels);
  result.microphone.segments = { loud_level: round(seg.loudLevel), first_loud_s: round(seg.first, 3),
    last_loud_s: round(seg.last, 3), pause: seg.pause && { start_s: round(seg.pause.start, 3), end_s: round(seg.pause.end, 3) } };
  const pauseOk = seg.pause && seg.pause.end - seg.pause.start >= 1.0;
  check('pause_found', pauseOk, { pause: result.microphone.segments.pause });
  // The mouth's activation: the sum of its weights (MOUTH), i.e. the distance from
  // ARKit's neutral face (all weights 0). Speech moves different weights for different
  // sounds (jawOpen, mouthPucker, mouthClose, mouthStretch...), and a model's silence need
  // not be exactly neutral (the default model holds jawOpen near 0.15-0.2), so the pause
  // is compared with the speech rather than with 0.
  const loudSet = new Set(seg.loud.map((t) => Math.round(t * 50)));
  const speechFrames = mic.trace.filter((f) => loudSet.has(Math.round(f.time * 50)) || loudSet.has(Math.round(f.time * 50) - 1));
  const pauseFrames = pauseOk ? mic.trace.filter((f) => f.time > seg.pause.start + pauseMargin && f.time < seg.pause.end - pauseMargin) : [];
  const activation = (f) => MOUTH.reduce((sum, n) => sum + (f[n] ?? 0), 0);
  const speechAct = speechFrames.map(activation);
  const pauseAct = pauseFrames.map(activation);
  const jaw = (frames) => frames.map((f) => f.jawOpen);
  const mouth = {
    speech_frames: speechFrames.length, pause_frames: pauseFrames.length,
    activation_speech_p10: round(quantile(speechAct, 0.1)), activation_speech_p50: round(quantile(speechAct, 0.5)),
    activation_speech_p90: round(quantile(speechAct, 0.9)),
    activation_pause_p10: round(quantile(pauseAct, 0.1)), activation_pause_p50: round(quantile(pauseAct, 0.5)),
    activation_pause_mean: round(mean(pauseAct)), activation_pause_p75: round(quantile(pauseAct, 0.75)),
    activation_pause_max: round(quantile(pauseAct, 1)),
    jaw_speech_p10: round(quantile(jaw(speechFrames), 0.1)), jaw_speech_p90: round(quantile(jaw(speechFrames), 0.9)),
    jaw_pause_mean: round(mean(jaw(pauseFrames))),
  };
  for (const name of ['jawOpen', 'mouthPucker', 'mouthClose', 'mouthFunnel', 'mouthStretchLeft']) {
    mouth[`${name}_speech_max`] = round(quantile(speechFrames.map((f) => f[name] ?? 0), 1));
    mouth[`${name}_pause_max`] = round(quantile(pauseFrames.map((f) => f[name] ?? 0), 1));
  }
  result.microphone.mouth = mouth;
  const speechP50 = mouth.activation_speech_p50 ?? 0;
  check('mouth_moves_in_speech', speechFrames.length > 30 && speechP50 > 0.5
    && mouth.activation_speech_p90 - mouth.activation_speech_p10 > 0.3,
  { activation_p10: mouth.activation_speech_p10, activation_p50: mouth.activation_speech_p50,
    activation_p90: mouth.activation_speech_p90, jaw_p10: mouth.jaw_speech_p10, jaw_p90: mouth.jaw_speech_p90 });
  // At rest for much of the pause (its median), and fully at some point (its 10th
  // percentile): with 2 s feature windows the default model still stirs in a pause of room
  // noise, measured offline at 0.26-0.40 (median) and 0.13-0.14 (p10) of the speech's
  // median activation over lead-ins of 0-0.75 s.
  check('mouth_rests_in_pause', pauseFrames.length > 10 && mouth.activation_pause_p50 < 0.55 * speechP50
    && mouth.activation_pause_p10 < 0.3 * speechP50,
  { activation_pause_p10: mouth.activation_pause_p10, activation_pause_p50: mouth.activation_pause_p50,
    activation_pause_mean: mouth.activation_pause_mean, activation_pause_max: mouth.activation_pause_max,
    activation_speech_p50: mouth.activation_speech_p50, jaw_pause_mean: mouth.jaw_pause_mean });
  const poses = mic.trace.filter((f) => f.pose).map((f) => f.pose);
  check('pose_arrived', poses.length === mic.trace.length && poses.every((p) => p.length === 3 && p.every(Number.isFinite))
    && poses.some((p) => Math.hypot(...p) > 1e-4) && poses.every((p) => Math.hypot(...p) < 0.6),
  { frames_with_pose: poses.length, max_angle_deg: round(Math.max(0, ...poses.map((p) => Math.hypot(...p))) * 180 / Math.PI, 2) });
  check('latency_reported', Number.isFinite(beforeStop.latency.p50_ms) && Number.isFinite(mic.latency.lookahead_ms),
    { ...beforeStop.latency });
  // What the page showed (frames played out of its buffer at their audio's time) moved too.
  const shownJaw = mic.shown.map((f) => f[1]);
  check('shown_mouth_moved', shownJaw.length >= 5 && (quantile(shownJaw, 0.95) - quantile(shownJaw, 0.05)) > 0.08,
    { shown: shownJaw.length, shown_jaw_p95: round(quantile(shownJaw, 0.95)), shown_jaw_p05: round(quantile(shownJaw, 0.05)) });

  // The head on screen.
  const png = await stage.screenshot({ path: join(out, 'head.png') });
  const cover = coverage(Buffer.from(png));
  result.screenshot = { path: join(out, 'head.png'), ...cover, fraction: round(cover.fraction) };
  check('screenshot_shows_head', cover.fraction > 0.05 && cover.fraction < 0.95, { fraction: round(cover.fraction) });

  // -- a file, streamed while it plays --
  if (!noFile) {
    const input = await tab.$('#file');
    await input.uploadFile(wav);
    await tab.waitForFunction('hava.mode === "file" && ["streaming", "error", "closed"].includes(hava.state)', { timeout: 60000 });
    await tab.waitForFunction('["ended", "error", "closed"].includes(hava.state)', { timeout: (seconds * 2 + 60) * 1000 });
    await sleep(Math.max(500, (await tab.evaluate(() => hava.latency.delay_ms || 0)) + 300));
    const file = await tab.evaluate(() => ({ state: hava.state, end: hava.end, error: hava.error,
      framesReceived: hava.framesReceived, framesShown: hava.framesShown, framesLate: hava.framesLate,
      audioSeconds: hava.audioSeconds, latency: hava.latency, jaw: hava.trace.map((f) => f.jawOpen) }));
    const fileExpected = Math.floor(file.audioSeconds * fps);
    result.file = { state: file.state, end: file.end, audio_seconds: round(file.audioSeconds, 3),
      frames_received: file.framesReceived, frames_shown: file.framesShown, frames_late: file.framesLate,
      latency: file.latency, jaw_p90: round(quantile(file.jaw, 0.9)) };
    check('file_streamed', file.state === 'ended' && Math.abs(file.audioSeconds - seconds) < 0.05
      && Math.abs(file.framesReceived - fileExpected) <= 2 && quantile(file.jaw, 0.9) > 0.1,
    { state: file.state, error: file.error, frames: file.framesReceived, expected: fileExpected });
    // Shown in step with the sound: frames came before their audio played (few late: a
    // late frame is shown as it arrives, behind the sound), and the frame shown was the
    // one of the audio then heard (within 2 frames).
    check('file_in_sync', file.framesShown > 0 && file.framesLate <= 0.05 * file.framesReceived
      && file.latency.behind_p50_ms !== null && file.latency.behind_p50_ms <= 2000 / fps,
    { shown: file.framesShown, late: file.framesLate, received: file.framesReceived,
      behind_p50_ms: file.latency.behind_p50_ms, behind_max_ms: file.latency.behind_max_ms,
      delay_ms: file.latency.delay_ms, latency_max_ms: file.latency.max_ms });
  }

  // -- offline playback of a `hava animate` GLB with its audio --
  if (glb) {
    if (glbAudio) await (await tab.$('#glbaudio')).uploadFile(resolve(glbAudio));
    await (await tab.$('#glb')).uploadFile(resolve(glb));
    await tab.waitForFunction('(hava.mode === "offline" && hava.offline.time > 0.1) || hava.state === "error"', { timeout: 60000 });
    const t0 = await tab.evaluate(() => hava.offline && hava.offline.time);
    await sleep(1500);
    const off = await tab.evaluate(() => ({ mode: hava.mode, error: hava.error, offline: hava.offline }));
    await stage.screenshot({ path: join(out, 'offline.png') });
    result.offline = { ...off.offline, start_time: t0 };
    check('offline_plays', off.mode === 'offline' && off.offline && off.offline.time > (t0 ?? 0) + 0.8
      && off.offline.jawOpenMax > 0.05, { error: off.error, ...off.offline });
  }

  Object.assign(result, await tab.evaluate(() => ({ messages: hava.messages, render_fps: hava.renderFps })));
  check('no_page_errors', pageErrors.length === 0, { page_errors: pageErrors, console_errors: consoleErrors });
  result.microphone.trace_head = mic.trace.slice(0, 3);
  writeFileSync(join(out, 'trace.json'), JSON.stringify({ trace: mic.trace, levels: mic.levels, shown: mic.shown }));
} catch (e) {
  result.failures.push('exception');
  result.error = String(e && e.stack || e);
} finally {
  await browser.close();
}
result.ok = result.failures.length === 0;
if (!result.ok) code = 1;
writeFileSync(join(out, 'result.json'), JSON.stringify(result, null, 2));
console.log(JSON.stringify(result));
process.exit(code);
