#!/usr/bin/env bash
# Mutation testing with cargo-mutants, in shards, with proptest's failure persistence off.
#
# Usage:
#   scripts/mutants.sh [-p PACKAGE] [-n SHARDS] [-o OUT_DIR] [-- CARGO_MUTANTS_ARGS...]
#
#   -p PACKAGE  crate to mutate (default: palpate-controller; e.g. palpate-adapters)
#   -n SHARDS   shards run side by side, one cargo-mutants job each (default: 2, one per core)
#   -o OUT_DIR  where the shard copies and results go (default: target/mutants-run)
#   -t TARGET   the built target directory each shard starts from (default: ./target). A
#               dedicated one keeps the copies small: CARGO_TARGET_DIR=target/mutants-target
#               cargo test -p PACKAGE --no-run, then -t target/mutants-target
#   after `--`  passed to every shard's cargo-mutants, e.g.
#                 -- -f controller/src/controller.rs          (one file)
#                 -- -F 'Controller::on_force'                (functions matching a regex)
#                 -- --baseline skip --timeout 300            (skip the unmutated run)
#
# Setup: `cargo install cargo-mutants --locked` (written for 27.1.0) and one ordinary
# `cargo test -p PACKAGE --no-run`, so that target/ (or TARGET) holds the built dependencies.
#
# Why copies: cargo-mutants' own scratch copies do not keep file times, so cargo rebuilds
# every dependency in each of them (minutes on this machine). Instead each shard gets a
# `tar` copy of the tree *with* target/ (times kept, dependencies stay fresh) and
# runs `cargo mutants --in-place --shard k/n` in it; the worktree itself is never mutated.
#
# Why no persistence: a proptest failure under one mutant would otherwise be saved to a
# `*.proptest-regressions` file and replayed against every later mutant in that copy,
# catching them with a seed found for another mutant. PROPTEST_DISABLE_FAILURE_PERSISTENCE
# (honoured by proptest 1.x: it sets `failure_persistence = None`) turns off both saving
# and replaying; the committed seeds are still replayed by the ordinary `cargo test`.
#
# Output: per shard `OUT_DIR/shard-K/mutants.out/`, then per file and per crate
# caught / missed / unviable / timeout and the score (caught + timeout) / (caught + missed +
# timeout): a mutant that makes the suite hang is detected, since the suite never passes on it,
# and the list of missed mutants in `OUT_DIR/missed.txt`.
#
# MUTANTS_NICE=N runs the shards at niceness N (default 19, so that the run yields to other work;
# a lower value lets it take the cores from other nice-19 jobs such as fuzzing).
# The whole body is one function, called on the last line: bash reads a script while it runs it,
# so an edit to this file during a run cannot change what the run does.
set -euo pipefail

main() {

package=palpate-controller
shards=2
root=$(cd "$(dirname "$0")/.." && pwd)
out="$root/target/mutants-run"
target_dir="$root/target"
while [[ $# -gt 0 ]]; do
    case "$1" in
        -p) package=$2; shift 2 ;;
        -n) shards=$2; shift 2 ;;
        -o) out=$2; shift 2 ;;
        -t) target_dir=$2; shift 2 ;;
        --) shift; break ;;
        -h|--help) sed -n '2,40p' "$0"; exit 0 ;;
        *) echo "unknown argument: $1 (see --help)" >&2; exit 2 ;;
    esac
done
extra=("$@")

command -v cargo-mutants >/dev/null || { echo "cargo-mutants is not installed" >&2; exit 2; }
mkdir -p "$out"
out=$(cd "$out" && pwd)
[[ -d $target_dir ]] || { echo "no target directory at $target_dir (see --help)" >&2; exit 2; }
target_dir=$(cd "$target_dir" && pwd)
export PROPTEST_DISABLE_FAILURE_PERSISTENCE=1

pids=()
for ((k = 0; k < shards; k++)); do
    copy="$out/tree-$k"
    # A fresh copy with file times kept (tar does): the sources without target/, then the
    # chosen target directory as the copy's target/ (without any mutation run in it).
    rm -rf "$copy"
    mkdir -p "$copy/target"
    tar -C "$root" --exclude=./target --exclude=./fuzz/target --exclude='./mutants.out*' -cf - . |
        tar -C "$copy" -xf -
    tar -C "$target_dir" --exclude=./mutants-run --exclude=./mutants-target --exclude='./mutants.out*' \
        -cf - . | tar -C "$copy/target" -xf -
    (
        cd "$copy"
        nice -n "${MUTANTS_NICE:-19}" cargo mutants -p "$package" --in-place --shard "$k/$shards" \
            --no-shuffle -o "$out/shard-$k" "${extra[@]}" >"$out/shard-$k.log" 2>&1 || true
    ) &
    pids+=($!)
    echo "shard $k/$shards: pid $!, log $out/shard-$k.log"
done
for pid in "${pids[@]}"; do
    wait "$pid"
done

: >"$out/missed.txt"
for ((k = 0; k < shards; k++)); do
    cat "$out/shard-$k/mutants.out/missed.txt" >>"$out/missed.txt" 2>/dev/null || true
done

# One line per mutant and outcome: "outcome<TAB>file".
for ((k = 0; k < shards; k++)); do
    for outcome in caught missed unviable timeout; do
        f="$out/shard-$k/mutants.out/$outcome.txt"
        [[ -f $f ]] || continue
        awk -v o="$outcome" -F: 'NF { print o "\t" $1 }' "$f"
    done
done | awk -F'\t' -v pkg="$package" '
    { n[$2, $1]++; files[$2] = 1; total[$1]++ }
    function line(name, c, m, u, t) {
        d = c + m + t
        printf "%-36s %7d %7d %9d %8d %8s\n", name, c, m, u, t, d ? sprintf("%.1f %%", 100 * (c + t) / d) : "-"
    }
    END {
        printf "%-36s %7s %7s %9s %8s %8s\n", "file", "caught", "missed", "unviable", "timeout", "score"
        for (f in files) line(f, n[f, "caught"], n[f, "missed"], n[f, "unviable"], n[f, "timeout"])
        line("crate " pkg, total["caught"], total["missed"], total["unviable"], total["timeout"])
    }' | tee "$out/summary.txt"
echo "missed mutants: $out/missed.txt ($(wc -l <"$out/missed.txt"))"
}

main "$@"
