#!/usr/bin/env bash
# Runs hava's fuzz targets (crates/fuzz, through cargo-fuzz's project in fuzz/) for a time
# budget each and prints one table row per target: executions, their rate, coverage, the
# corpus it grew, and whether it found anything. Exits non-zero when a target crashed.
#
#   scripts/fuzz/run.sh [--seconds N] [--runs R] [--seed S] [--report FILE] [target ...]
#
# Needs a nightly toolchain (libFuzzer's instrumentation) and cargo-fuzz (`cargo install
# cargo-fuzz`). Limits per input: the target's time (10 s for most; a hang), 2 GiB RSS (libFuzzer), and the target's own
# heap bound (hava_fuzz::MemoryBound, checked inside the target). Crashes are written to
# fuzz/artifacts/<target>/; each one found becomes a file in fuzz/regressions/<target>/,
# which `cargo test -p hava-fuzz` replays. New inputs go to a working corpus beside the
# build, not to the committed fuzz/corpus/. --seed and --runs (executions per target, with
# --seconds as the ceiling) make a run repeatable: the same inputs on any machine, which
# is what CI runs, so it cannot turn red by luck or by a faster machine.
set -euo pipefail
cd "$(dirname "$0")/../.."

seconds=60
seed=0
runs=-1
report=""
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --report) report="$2"; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) targets+=("$1"); shift ;;
  esac
done

toolchain="${HAVA_FUZZ_TOOLCHAIN:-nightly}"
if ! cargo "+$toolchain" --version >/dev/null 2>&1; then
  echo "fuzz: SKIPPED: no $toolchain toolchain (rustup toolchain install $toolchain)" >&2
  exit 3
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "fuzz: SKIPPED: cargo-fuzz is not installed (cargo install cargo-fuzz)" >&2
  exit 3
fi

# Names, -max_len and -timeout from the targets themselves (crates/fuzz on stable, in the
# main workspace's target dir).
declare -A max_len timeout
while read -r name len limit; do
  max_len[$name]=$len
  timeout[$name]=$limit
done < <(cargo run --quiet -p hava-fuzz -- list)
if [ "${#targets[@]}" -eq 0 ]; then
  mapfile -t targets < <(printf '%s\n' "${!max_len[@]}" | sort)
fi
for t in "${targets[@]}"; do
  [ -n "${max_len[$t]:-}" ] || { echo "fuzz: no target named $t" >&2; exit 2; }
done

export CARGO_TARGET_DIR="${HAVA_FUZZ_TARGET_DIR:-$PWD/fuzz/target}"
work="$CARGO_TARGET_DIR/hava-corpus"
if [ "$runs" != -1 ]; then
  # Repeatable runs start from the committed corpora alone, not what earlier runs found.
  work=$(mktemp -d)
fi
echo "fuzz: building the targets ($toolchain, AddressSanitizer, debug assertions and overflow checks from fuzz/Cargo.toml)" >&2
cargo "+$toolchain" fuzz build -O --fuzz-dir fuzz

rows=()
failed=0
for t in "${targets[@]}"; do
  mkdir -p "$work/$t" "fuzz/artifacts/$t"
  dirs=("$work/$t")
  for d in "fuzz/corpus/$t" "fuzz/regressions/$t"; do
    [ -d "$d" ] && dirs+=("$d")
  done
  log="$work/$t.log"
  set +e
  cargo "+$toolchain" fuzz run -O --fuzz-dir fuzz "$t" "${dirs[@]}" -- \
    -max_total_time="$seconds" -timeout="${timeout[$t]}" -rss_limit_mb=2048 -max_len="${max_len[$t]}" \
    -seed="$seed" -runs="$runs" -print_final_stats=1 -artifact_prefix="fuzz/artifacts/$t/" >"$log" 2>&1
  status=$?
  set -e
  # A crashed run may print no final stats: nothing found is a zero, not the end of the run.
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)
  cov=$(grep -o ' cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || true)
  corpus=$(find "$work/$t" -type f | wc -l)
  if [ "$status" -eq 0 ]; then
    result="ok"
  else
    failed=1
    artifact=$(ls -t "fuzz/artifacts/$t" 2>/dev/null | head -1)
    result="CRASH (exit $status) fuzz/artifacts/$t/${artifact:-?}; log $log"
    grep -m3 -E 'panicked|ERROR: libFuzzer|ERROR: AddressSanitizer' "$log" >&2 || true
  fi
  rows+=("| $t | $seconds | ${execs:-0} | ${rate:-0} | ${cov:-0} | $corpus | $result |")
  echo "fuzz: $t: ${execs:-0} executions, ${rate:-0}/s, cov ${cov:-0}: $result" >&2
done

table="| target | seconds | executions | per second | coverage (edges) | working corpus | result |
|---|---|---|---|---|---|---|
$(printf '%s\n' "${rows[@]}")"
echo "$table"
if [ -n "$report" ]; then
  printf '%s\n' "$table" >"$report"
fi
exit "$failed"
