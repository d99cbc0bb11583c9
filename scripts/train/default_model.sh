#!/usr/bin/env bash
# Trains the rig corpus's model (assets/models/rig.safetensors, the default model until
# scripts/train/ict_model.sh retrained it through the ICT head, and its starting point) from scratch:
# synthetic corpus of the default face -> Whisper base features -> stage 1 -> stage 2 ->
# one f16 checkpoint -> the articulation gates on held-out voices. Every step is
# resumable: rerun the script after an interruption and it continues where it stopped
# (training with --resume, finished steps skipped).
#
#   scripts/train/default_model.sh [WORK_DIR]      (default: runs/default-model)
#
# Needs a release build of hava on PATH or HAVA_BIN, espeak-ng, and `hava setup` done.
# About 4.5 hours on 2 cores (features 35 min, stage 1 1.5 h + 1 h + 25 + 35 min, stage 2 10 min).
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
work="${1:-$repo/runs/default-model}"
hava="${HAVA_BIN:-hava}"
split="$repo/assets/models/default_split.txt"
face="$repo/assets/face"
mkdir -p "$work"
# These stages were trained on Whisper's padded 30 s windows: the shipped config less its
# `fit_frames` (scripts/train/fitted_windows.sh moves the model to fitted windows).
config="$work/padded.toml"
grep -v '^fit_frames' "$repo/assets/models/default.toml" > "$config"

# 17 voices, 40 sentences each, 60 fps: the 10 training voices of hava-synth's default set
# (5 languages), then 3 English voices and 4 French/German/Japanese/Spanish voices that
# only validate and test (default_split.txt names them).
voices="en-us,en-us+f3,en-gb+m3,en-gb-x-rp+f2,en-us+m7,en-gb-scotland+f4,fr-fr+m1,de+f2,es+m2,ja+f1"
voices="$voices,en-029+m4,en-us-nyc+f5,en-gb-x-gbclan+m2,fr-be+f4,de+m5,ja+m3,es-419+f3"
if [ ! -f "$work/corpus/synth.json" ]; then
  "$hava" data synth --template "$face/canonical_face.obj" --rig "$face/rig.toml" \
    --out "$work/corpus" --sentences 40 --seed 1 --voices "$voices"
fi
# Whisper states once per sequence; reruns skip the files already written.
"$hava" features "$work/corpus" --backend whisper-base

resume() { [ -f "$1/state.safetensors" ] && echo --resume || true; }
# warm_restart RUN FROM CORPUS EPOCHS: stage 1 in $work/RUN starting from FROM's best
# weights (or resuming RUN), lr 3e-4 with the config's cosine decay.
warm_restart() {
  local start=(--init "$work/$2/best.safetensors")
  [ -f "$work/$1/state.safetensors" ] && start=(--resume)
  "$hava" train stage1 --data "$work/$3" --config "$config" --split-file "$split" \
    --topology "$face/canonical_face.obj" --rig "$face/rig.toml" \
    --out "$work/$1" --epochs "$4" --lr 3e-4 "${start[@]}"
}
"$hava" train stage1 --data "$work/corpus" --config "$config" --split-file "$split" \
  --topology "$face/canonical_face.obj" --rig "$face/rig.toml" \
  --out "$work/stage1" $(resume "$work/stage1")
# A warm restart: 10 more epochs from the best weights, lr 3e-4 decayed (cosine) to 1.5e-5.
# (Held-out: E_vl 1.94 -> 1.90 mm, cross-language 1.86 -> 1.78 mm, closure recall +0.015.)
warm_restart stage1-ft stage1 corpus 10
# The mouth leads the sound: the same corpus with every viseme 100 ms before its phoneme
# (the audio is identical, so the features are shared), and 4 more epochs from there. Real
# lips anticipate; trained without a lead the model's lips trailed a real speaker's by
# ~100 ms (hava eval-video: pooled lip-gap r 0.19 -> 0.47 with the lead).
if [ ! -f "$work/corpus-lead/synth.json" ]; then
  "$hava" data synth --template "$face/canonical_face.obj" --rig "$face/rig.toml" \
    --out "$work/corpus-lead" --sentences 40 --seed 1 --voices "$voices" --viseme-lead-ms 100
  ln -sfn "$work/corpus/features" "$work/corpus-lead/features"
fi
warm_restart stage1-lead stage1-ft corpus-lead 4
# And a second warm restart there (6 epochs): closure recall on the led corpus 0.64 -> 0.72-0.74.
warm_restart stage1-lead2 stage1-lead corpus-lead 6
"$hava" train stage2 --data "$work/corpus" --config "$config" --split-file "$split" \
  --out "$work/stage2" $(resume "$work/stage2")

"$hava" model pack --stage1 "$work/stage1-lead2/best.safetensors" \
  --stage2 "$work/stage2/best.safetensors" --out "$repo/assets/models/rig.safetensors" --f16

# The gates (README "The default model"): articulation on voices never trained on.
for s in test_voices test_languages; do
  "$hava" eval --data "$work/corpus-lead" --split-file "$split" --split "$s" \
    --model "$repo/assets/models/rig.safetensors" --model template --out "$work/eval-$s"
done
# Against real people, when the test-only video is at hand.
videos="$repo/../shared/assets/video/obama"
if [ -d "$videos" ]; then
  "$hava" eval-video "$videos"/clip0*.mp4 --model "$repo/assets/models/rig.safetensors" \
    --out "$work/eval-video"
fi
