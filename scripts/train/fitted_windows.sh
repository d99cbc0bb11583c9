#!/usr/bin/env bash
# The default model moved to fitted Whisper windows (README "Fitted Whisper windows"): the speech
# encoder runs on the audio there is (`fit_frames = 50` in assets/models/default.toml: a
# clip's window is its length rounded up to 1 s, not Whisper's padded 30 s), six to nine
# times less encoder work, but features that differ from the padded ones (relative
# difference ~0.4), so the model is fine-tuned on them. Starts from the model
# scripts/train/ict_model.sh made on padded windows (the default.safetensors of git rev
# 6b49de4, or HAVA_BASE_MODEL), remakes its corpus (the same voices, seeds and sentences:
# 17 voices x 24 sentences, then 24 more training voices x 16 joined with `hava data
# merge`), computes the fitted features and trains stage 1 EPOCHS epochs at lr 3e-4 with
# the config's cosine decay, the split's validation voice choosing the checkpoint; then
# EPOCHS more with the shipped config's window centred 6 frames (100 ms, the corpus's viseme
# lead) after its frame (`window_lead = 6`: the mouth moves ahead of its sound, so it hears
# the sound it prepares for). Stage 2 (head pose, log-mel input) is kept. Writes
# assets/models/default.safetensors and the gates on the held-out voices.
#
#   bash scripts/train/fitted_windows.sh [WORK_DIR] [EPOCHS]
#
# Rerunning resumes (--resume; finished steps are skipped). Needs a release hava on PATH or
# HAVA_BIN, espeak-ng and `hava setup`.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
work="${1:-$repo/runs/fitted-windows}"
epochs="${2:-6}"
hava="${HAVA_BIN:-hava}"
config="$repo/assets/models/default.toml"
split="$repo/assets/models/default_split.txt"
face="$repo/assets/face"
out="$repo/assets/models/default.safetensors"
rig="$repo/assets/models/rig.safetensors"
mkdir -p "$work"
base="${HAVA_BASE_MODEL:-$work/padded.safetensors}"
if [ ! -f "$base" ]; then
  git -C "$repo" show 6b49de4:assets/models/default.safetensors > "$base.tmp"
  mv "$base.tmp" "$base"
fi

# The corpus commands of scripts/train/ict_model.sh.
# shellcheck source=ict_voices.sh
source "$repo/scripts/train/ict_voices.sh"
synth() {
  [ -f "$work/$1/synth.json" ] && return
  "$hava" data synth --head ict --template "$face/canonical_face.obj" --rig "$face/rig.toml" \
    --out "$work/$1" --sentences "$3" --seed "$2" --voices "$4" --viseme-lead-ms 100
}
synth base 1 24 "$voices"
synth extra 2 16 "$extra"
[ -f "$work/corpus/dataset.json" ] || "$hava" data merge "$work/base" "$work/extra" --out "$work/corpus"
# The features the config names (fitted windows).
"$hava" features "$work/corpus" --config "$config"

# The fitted-window stages read the centred window: the shipped config less its lead.
centred="$work/centred.toml"
grep -v '^window_lead' "$config" > "$centred"

# train RUN FROM CONFIG: stage 1 in $work/RUN from FROM's weights (or resuming RUN).
train() {
  local start=(--init "$2")
  [ -f "$work/$1/state.safetensors" ] && start=(--resume)
  "$hava" train stage1 --data "$work/corpus" --config "$3" --split-file "$split" \
    --topology "$face/canonical_face.obj" --rig "$face/rig.toml" \
    --out "$work/$1" --epochs "$epochs" --lr 3e-4 "${start[@]}"
}
train stage1 "$base" "$centred"
# A warm restart from the best of those: validation was still falling at the end.
train stage1-2 "$work/stage1/best.safetensors" "$centred"
fitted="$work/fitted.safetensors"
"$hava" model pack --stage1 "$work/stage1-2/best.safetensors" --stage2 "$rig" --out "$fitted" --f16
# The window moved ahead by the lead (EPOCHS_LEAD epochs, default 10).
epochs="${EPOCHS_LEAD:-10}" train stage1-lead "$fitted" "$config"
"$hava" model pack --stage1 "$work/stage1-lead/best.safetensors" --stage2 "$rig" --out "$out" --f16

# The padded model reads other features than corpus/features holds: it is evaluated on a
# view of the corpus without them (its features computed on the fly, test splits only).
mkdir -p "$work/corpus-padded"
for f in "$work/corpus"/*; do
  [ "$(basename "$f")" = features ] || ln -sfn "$f" "$work/corpus-padded/"
done
for s in test_voices test_languages; do
  "$hava" eval --data "$work/corpus" --split-file "$split" --split "$s" \
    --model "$out" --model "$fitted" --model template --out "$work/eval-$s"
  "$hava" eval --data "$work/corpus-padded" --split-file "$split" --split "$s" \
    --model "$base" --out "$work/eval-$s-padded"
done
