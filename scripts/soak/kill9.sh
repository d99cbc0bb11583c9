#!/usr/bin/env bash
# Kill -9 soak: hava's long jobs killed at random moments must leave nothing half-written
# and continue (or restart) to the result an uninterrupted run gives.
#
#   scripts/soak/kill9.sh [--kills N] [--work DIR] [--hava BIN]
#
# - `hava train stage1` and `stage2` (tiny log-mel config, a small synthetic corpus): an
#   uninterrupted run, then the same run SIGKILLed at random moments (N kills per stage,
#   default 20; the moments fall in start-up, steps, epoch ends and checkpoint writes) and
#   resumed each time with --resume until it finishes. Its best/last checkpoints must equal
#   the uninterrupted run's bit for bit in every tensor and in the metadata (the provenance
#   differs only in the command line it records).
# - `hava animate`, `hava features` and `hava data synth` killed mid-way (N/4 kills each):
#   every file under a final name equals a clean run's (nothing half-written is left
#   where users look), and a rerun into the same folder gives the clean run's result and
#   clears the hidden temporaries the killed processes left (`.NAME.tmp-PID-N`, staging
#   folders), which are counted after the last kill.
# - `hava experiment synth --quick` (log-mel) killed N/4 times and continued with --resume
#   each time (from its very start on: a kill may leave only the folder): after each kill
#   every file under a final name is whole; the finished folder equals a clean run's
#   (checkpoints bit for bit, reports and logs but their wall-clock fields).
# Prints one line per job with its kills and what was checked; exits non-zero on the first
# broken promise. Needs espeak-ng (the corpus) and python3 with numpy (checkpoint compare).
set -euo pipefail
cd "$(dirname "$0")/../.."
repo=$PWD

kills=20
work=""
hava=""
while [ $# -gt 0 ]; do
  case "$1" in
    --kills) kills="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --hava) hava="$2"; shift 2 ;;
    -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ -z "$hava" ]; then
  cargo build --quiet --release -p hava-cli
  hava="${CARGO_TARGET_DIR:-$repo/target}/release/hava"
fi
work="${work:-$(mktemp -d)}"
mkdir -p "$work"
# Absolute: the outputs record the paths they were given, and compare.py sets them aside.
work=$(cd "$work" && pwd)
echo "soak: work folder $work, $kills kills per training stage" >&2

fail() { echo "soak: FAILED: $*" >&2; exit 1; }

# Random sleep in [lo, hi) seconds, from bash's RANDOM (seeded, so a run can be repeated).
RANDOM=${HAVA_SOAK_SEED:-42}
pause() { awk -v lo="$1" -v hi="$2" -v r="$RANDOM" 'BEGIN { printf "%.3f", lo + (hi - lo) * r / 32768 }'; }

# Starts "$@" in the background, SIGKILLs it after a random pause in [lo, hi) unless it
# ended first; sets $ended to 1 when the command finished on its own (exit 0).
ended=0
kill_after() {
  local lo="$1" hi="$2"
  shift 2
  "$@" >/dev/null 2>"$work/last.err" &
  local pid=$!
  sleep "$(pause "$lo" "$hi")"
  if kill -0 "$pid" 2>/dev/null; then
    kill -9 "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
    ended=0
  else
    if wait "$pid"; then ended=1; else fail "$* exited with an error: $(tail -1 "$work/last.err")"; fi
  fi
}

# --- a small corpus and the tiny config ---------------------------------------------
data="$work/data"
if [ ! -f "$data/templates.pkl" ]; then
  "$hava" data synth --template assets/face/canonical_face.obj --rig assets/face/rig.toml \
    --out "$data" --sentences 3 --voices en-us,fr-fr,de --seed 1 >/dev/null
fi
config="$repo/scripts/soak/tiny.toml"

# --- training: straight vs killed-and-resumed ---------------------------------------
# Epochs so that an uninterrupted run takes tens of seconds: kills every 0.05-2 s then
# land in start-up, steps, epoch ends and state writes (every 3 steps) alike.
# Stage 2 is quicker per epoch: 100 epochs keep CI's short soak (4 kills) short, 300 leave
# room for 20 kills and more before a resumed run finishes on its own.
declare -A epochs=([stage1]=30 [stage2]=$((kills >= 10 ? 300 : 100)))
for stage in stage1 stage2; do
  args=(train "$stage" --data "$data" --config "$config" --topology assets/face/canonical_face.obj
        --seed 7 --epochs "${epochs[$stage]}" --save-every 3)
  straight="$work/$stage-straight"
  rm -rf "$straight"
  start=$(date +%s.%N)
  "$hava" "${args[@]}" --out "$straight" >/dev/null 2>"$work/last.err" || fail "$stage straight run: $(tail -1 "$work/last.err")"
  took=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.2f", b - a }')
  killed="$work/$stage-killed"
  rm -rf "$killed"
  n=0
  ended=0
  while [ "$ended" -eq 0 ]; do
    resume=()
    [ -f "$killed/state.safetensors" ] && resume=(--resume)
    if [ "$n" -lt "$kills" ]; then
      kill_after 0.05 2.0 "$hava" "${args[@]}" --out "$killed" "${resume[@]}"
      [ "$ended" -eq 0 ] && n=$((n + 1))
    else
      "$hava" "${args[@]}" --out "$killed" "${resume[@]}" >/dev/null 2>"$work/last.err" \
        || fail "$stage final resume: $(tail -1 "$work/last.err")"
      ended=1
    fi
    # Whatever a kill left under a final name is whole.
    shopt -s nullglob
    cks=("$killed"/*.safetensors)
    shopt -u nullglob
    [ "${#cks[@]}" -eq 0 ] || python3 scripts/soak/compare.py whole "${cks[@]}" \
      || fail "$stage: a checkpoint is incomplete after a kill"
  done
  python3 scripts/soak/compare.py checkpoints "$straight/last.safetensors" "$killed/last.safetensors" \
    || fail "$stage: last checkpoint differs after $n kills"
  python3 scripts/soak/compare.py checkpoints "$straight/best.safetensors" "$killed/best.safetensors" \
    || fail "$stage: best checkpoint differs after $n kills"
  echo "soak: hava train $stage: $n kills (run of ${took} s), resumed to the same best and last checkpoints"
done

# --- jobs killed mid-way: what is under a final name equals a clean run's ----------
others=$((kills / 4 > 1 ? kills / 4 : 2))
speech="$repo/assets/speech/arctic_a0007.wav"
# $1: job name, $2: clean run's folder, $3: the killed runs' folder, then the command
# (its output folder is $3); the command is killed $others times, then run to the end.
soak_job() {
  local name="$1" clean="$2" out="$3" hi="$4"
  shift 4
  local hidden=""
  for _ in $(seq "$others"); do
    kill_after 0.05 "$hi" "$@"
    hidden=$(python3 scripts/soak/compare.py subset "$clean" "$out" --ignore synth.json --ignore features.json) \
      || fail "$name: a kill left a partial output under a final name"
  done
  "$@" >/dev/null 2>"$work/last.err" || fail "$name: rerun after kills: $(tail -1 "$work/last.err")"
  local after
  after=$(python3 scripts/soak/compare.py subset "$clean" "$out" --ignore synth.json --ignore features.json) \
    || fail "$name: the rerun differs from a clean run"
  case "$after" in
    *" 0 hidden temporaries") ;;
    *) fail "$name: the rerun left the killed runs' temporaries ($after)" ;;
  esac
  echo "soak: $name: $others kills, every output under its final name whole; the rerun equals a clean run and cleared the temporaries (after the last kill: $hidden)"
}

# animate, with the stage-1 model trained above (no speech model download needed).
model="$work/stage1-straight/best.safetensors"
animate=(animate "$speech" --model "$model" --pose none --formats npy,obj)
"$hava" "${animate[@]}" --out "$work/animate-clean" >/dev/null 2>&1 || fail "animate clean run"
rm -rf "$work/animate"
soak_job "hava animate" "$work/animate-clean" "$work/animate" 1.5 "$hava" "${animate[@]}" --out "$work/animate"

# features: log-mel features of the corpus.
"$hava" features "$data" --backend log-mel --out "$work/features-clean" >/dev/null 2>&1 || fail "features clean run"
rm -rf "$work/features"
soak_job "hava features" "$work/features-clean" "$work/features" 1.0 "$hava" features "$data" --backend log-mel --out "$work/features"

# data synth: a second corpus, restarted from scratch.
synth=(data synth --template assets/face/canonical_face.obj --rig assets/face/rig.toml --sentences 2 --voices en-us --seed 3)
"$hava" "${synth[@]}" --out "$work/synth-clean" >/dev/null 2>&1 || fail "data synth clean run"
rm -rf "$work/synth"
soak_job "hava data synth" "$work/synth-clean" "$work/synth" 2.0 "$hava" "${synth[@]}" --out "$work/synth"
# experiment synth: killed and resumed until it finishes, against a clean run.
experiment=(experiment synth --quick --features log-mel --template assets/face/canonical_face.obj
            --rig assets/face/rig.toml)
rm -rf "$work/experiment-clean" "$work/experiment"
start=$(date +%s.%N)
"$hava" "${experiment[@]}" --out "$work/experiment-clean" >/dev/null 2>"$work/last.err" \
  || fail "experiment clean run: $(tail -1 "$work/last.err")"
took=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.2f", b - a }')
n=0
ended=0
hidden=""
while [ "$ended" -eq 0 ]; do
  resume=()
  [ -d "$work/experiment" ] && resume=(--resume)
  if [ "$n" -lt "$others" ]; then
    # Within 60% of a clean run's time: a resumed run skips what is done, and each kill
    # should land before it ends.
    kill_after 0.05 "$(awk -v t="$took" 'BEGIN { printf "%.2f", t * 0.6 }')" \
      "$hava" "${experiment[@]}" --out "$work/experiment" "${resume[@]}"
    if [ "$ended" -eq 0 ]; then
      n=$((n + 1))
      hidden=$(python3 scripts/soak/compare.py complete "$work/experiment") \
        || fail "experiment synth: a kill left a partial file under a final name"
    fi
  else
    "$hava" "${experiment[@]}" --out "$work/experiment" "${resume[@]}" >/dev/null 2>"$work/last.err" \
      || fail "experiment synth: final resume: $(tail -1 "$work/last.err")"
    ended=1
  fi
done
python3 scripts/soak/compare.py experiment "$work/experiment-clean" "$work/experiment" >/dev/null \
  || fail "experiment synth: the resumed run differs from a clean run after $n kills"
echo "soak: hava experiment synth --quick: $n kills (run of ${took} s), every file under its final name whole after each; resumed to the clean run's folder (after the last kill: $hidden)"
echo "soak: passed"
