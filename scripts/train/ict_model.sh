#!/usr/bin/env bash
# The default model retrained on the corpus driven through the ICT head (README "The ICT
# head"): the same 17 voices, split and 100 ms viseme lead as scripts/train/default_model.sh,
# but every subject is one of ICT-FaceKit's identities and every frame its ARKit shapes at
# the default face's landmarks (`hava data synth --head ict`), so what the network learns is
# what the ICT head can show. Stage 1 starts from the rig corpus's model
# (assets/models/rig.safetensors, scripts/train/default_model.sh; or HAVA_BASE_MODEL: the
# speech-to-mouth mapping carries over, the shapes change) and trains EPOCHS epochs, then
# EPOCHS more from the best of those. Trained on 10 voices it fits them (held-out voices'
# lip gap r 0.84, its training voices' 0.99), so 24 more training voices are made apart
# (`--seed 2`, 16 sentences each, none with a held-out voice's accent), joined to the
# corpus with `hava data merge`, and stage 1 trains EPOCHS more on all 34 voices, twice (the
# second from the best of the first). Its stage 2 (head pose) is kept. Writes
# assets/models/default.safetensors. About 2.5 hours on 2 cores (features 25 + 15 min,
# stage 1 2 x 14 + 2 x 30 min, the evaluations 10 min). Then the gates
# on held-out voices, against the rig corpus's model, and against real people's lips when
# the test-only video is at hand.
#
#   bash scripts/train/ict_model.sh [WORK_DIR] [EPOCHS] [SENTENCES] [EXTRA_SENTENCES]
#
# Rerunning resumes: the corpus, features and training skip what exists (`--resume`).
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
work="${1:-$repo/runs/ict-model}"
epochs="${2:-8}"
sentences="${3:-24}"
extra_sentences="${4:-16}"
hava="${HAVA_BIN:-hava}"
split="$repo/assets/models/default_split.txt"
face="$repo/assets/face"
rig="${HAVA_BASE_MODEL:-$repo/assets/models/rig.safetensors}"
out="$repo/assets/models/default.safetensors"
mkdir -p "$work"
# These stages were trained on Whisper's padded 30 s windows: the shipped config less its
# `fit_frames` (scripts/train/fitted_windows.sh moves the model to fitted windows).
config="$work/padded.toml"
grep -v '^fit_frames' "$repo/assets/models/default.toml" > "$config"

# shellcheck source=ict_voices.sh
source "$repo/scripts/train/ict_voices.sh"

# synth DIR SEED SENTENCES VOICES: a corpus through the ICT head, with its features.
synth() {
  if [ ! -f "$work/$1/synth.json" ]; then
    "$hava" data synth --head ict --template "$face/canonical_face.obj" --rig "$face/rig.toml" \
      --out "$work/$1" --sentences "$3" --seed "$2" --voices "$4" --viseme-lead-ms 100
  fi
  "$hava" features "$work/$1" --backend whisper-base
}

# warm_start RUN FROM DATA: stage 1 in $work/RUN from FROM's weights (or resuming RUN) on
# $work/DATA, EPOCHS epochs at lr 3e-4 with the config's cosine decay.
warm_start() {
  local start=(--init "$2")
  [ -f "$work/$1/state.safetensors" ] && start=(--resume)
  "$hava" train stage1 --data "$work/$3" --config "$config" --split-file "$split" \
    --topology "$face/canonical_face.obj" --rig "$face/rig.toml" \
    --out "$work/$1" --epochs "$epochs" --lr 3e-4 "${start[@]}"
}
synth base 1 "$sentences" "$voices"
warm_start stage1 "$rig" base
# A second warm restart from the best of those (held-out closure recall 0.775 -> 0.781).
warm_start stage1-ft "$work/stage1/best.safetensors" base
synth extra 2 "$extra_sentences" "$extra"
[ -f "$work/corpus/dataset.json" ] || "$hava" data merge "$work/base" "$work/extra" --out "$work/corpus"
warm_start stage1-voices "$work/stage1-ft/best.safetensors" corpus
# And once more from the best of those (held-out gap r 0.860 -> 0.861, cross-language
# 0.871 -> 0.877, E_vl -1 to -4%).
warm_start stage1-voices2 "$work/stage1-voices/best.safetensors" corpus
"$hava" model pack --stage1 "$work/stage1-voices2/best.safetensors" --stage2 "$rig" \
  --out "$out" --f16

for s in test_voices test_languages; do
  "$hava" eval --data "$work/corpus" --split-file "$split" --split "$s" \
    --model "$out" --model "$rig" --model template \
    --out "$work/eval-$s"
done
videos="$repo/../shared/assets/video/obama"
if [ -d "$videos" ]; then
  for m in "$out" "$rig"; do
    "$hava" eval-video "$videos"/clip0*.mp4 --model "$m" --out "$work/eval-video-$(basename "$m" .safetensors)"
  done
fi
