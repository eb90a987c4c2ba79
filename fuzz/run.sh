#!/usr/bin/env bash
# Builds and runs every fuzz target for SECONDS each (default 600), one after another.
#
#   fuzz/run.sh [seconds]
#
# Uses `cargo +nightly fuzz` when a nightly toolchain is installed, else stable with `-s none`
# (no sanitizer: every palpate crate forbids `unsafe`, so ASan adds little but time).
# FUZZ_SANITIZER=address|none overrides the sanitizer on nightly (default: none).
# FUZZ_JOBS=N runs N libFuzzer processes per target (default 1).
# FUZZ_TARGETS="a b" restricts the targets.
# New inputs go to fuzz/work/<target> (ignored by git); fuzz/corpus/<target> is the committed seed
# corpus (`python3 fuzz/seeds.py` rewrites it); logs go to fuzz/logs/<target>.log.
# Needs cargo-fuzz: `cargo install cargo-fuzz --locked`.
set -euo pipefail

seconds="${1:-600}"
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here/.."

if rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
    toolchain=(+nightly)
    sanitizer="${FUZZ_SANITIZER:-none}"
else
    toolchain=()
    sanitizer=none
fi
jobs="${FUZZ_JOBS:-1}"
targets="${FUZZ_TARGETS:-$(cargo "${toolchain[@]}" fuzz list)}"

# -a: debug assertions, so integer overflow panics too.
cargo "${toolchain[@]}" fuzz build -s "$sanitizer" -a

mkdir -p "$here/logs"
for target in $targets; do
    mkdir -p "$here/corpus/$target" "$here/work/$target"
    log="$here/logs/$target.log"
    echo "== $target: ${seconds} s"
    status=0
    parallel=()
    if [ "$jobs" -gt 1 ]; then parallel=(-jobs="$jobs" -workers="$jobs"); fi
    cargo "${toolchain[@]}" fuzz run -s "$sanitizer" -a "$target" "$here/work/$target" "$here/corpus/$target" -- \
        -max_total_time="$seconds" "${parallel[@]}" -print_final_stats=1 \
        -rss_limit_mb=4096 -timeout=20 >"$log" 2>&1 || status=$?
    if [ "$jobs" -gt 1 ]; then cat fuzz-*.log >>"$log" 2>/dev/null && rm -f fuzz-*.log; fi
    execs="$(grep -h 'stat::number_of_executed_units' "$log" | awk '{s += $2} END {print s + 0}')"
    corpus="$(find "$here/work/$target" "$here/corpus/$target" -type f | wc -l)"
    echo "   executions: $execs   corpus: $corpus files   exit: $status   log: $log"
    if [ "$status" -ne 0 ]; then
        grep -h -m1 -A3 'panicked at\|ERROR: libFuzzer' "$log" || true
        echo "   artifacts: $(ls "$here/artifacts/$target" 2>/dev/null | tr '\n' ' ')"
    fi
done
