// hava's capture processor (AudioWorklet): collects the microphone's samples, mixed down
// to mono, into chunks of `chunkFrames` (processorOptions; default 20 ms) and posts each
// as {samples: Float32Array, frame: the context frame of its first sample} to the port
// the page gives it ({port}: the session worker's end of a MessageChannel, which sends
// them to `hava serve` as f32le at the AudioContext's rate; else its own port). On
// 'stop' it posts what it holds, then {done: true}, and stops. Outputs silence (it is
// connected to the destination through a muted gain only so that the graph pulls it).

class HavaCapture extends AudioWorkletProcessor {
  constructor(options) {
    super();
    const asked = options && options.processorOptions && options.processorOptions.chunkFrames;
    this.chunkFrames = Math.max(128, asked || Math.round(sampleRate * 0.02));
    this.buffer = new Float32Array(this.chunkFrames);
    this.filled = 0;
    this.firstFrame = 0;
    this.running = true;
    this.out = this.port;
    this.port.onmessage = (e) => {
      if (e.data && e.data.port) {
        this.out = e.data.port;
      } else if (e.data === 'stop' && this.running) {
        this.flush();
        this.out.postMessage({ done: true });
        this.running = false;
      }
    };
  }

  flush() {
    if (this.filled === 0) return;
    const samples = this.buffer.slice(0, this.filled);
    this.out.postMessage({ samples, frame: this.firstFrame }, [samples.buffer]);
    this.filled = 0;
  }

  process(inputs) {
    if (!this.running) return false;
    const input = inputs[0];
    // No input connected yet (or the track ended): nothing to capture this quantum.
    if (!input || input.length === 0) return true;
    const n = input[0].length;
    const channels = input.length;
    for (let i = 0; i < n; i++) {
      if (this.filled === 0) this.firstFrame = currentFrame + i;
      let s = 0;
      for (let c = 0; c < channels; c++) s += input[c][i];
      this.buffer[this.filled++] = s / channels;
      if (this.filled === this.chunkFrames) this.flush();
    }
    return true;
  }
}

registerProcessor('hava-capture', HavaCapture);
