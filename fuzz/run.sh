#!/usr/bin/env bash
# Runs the `decode` fuzz target for SECONDS (default 600) on the committed corpus
# fuzz/corpus/decode/, one job; new interesting inputs are added to that corpus (minimise it with
# `cargo fuzz cmin decode` before committing, docs/fuzzing.md). Exits non-zero on a crash (the
# input is in fuzz/artifacts/decode/). Prints how long it ran and how many inputs it executed.
#
#   fuzz/run.sh [SECONDS]
#
# Environment: FUZZ_SANITIZER=address (default) or none; CARGO_BUILD_JOBS (default 1).
set -euo pipefail

secs="${1:-600}"
case "$secs" in
'' | *[!0-9]*)
	echo "usage: fuzz/run.sh [SECONDS]" >&2
	exit 2
	;;
esac
sanitizer="${FUZZ_SANITIZER:-address}"

cd "$(dirname "${BASH_SOURCE[0]}")"
# cargo fuzz passes -Z flags (coverage passes, sanitizer); the toolchain is stable.
export RUSTC_BOOTSTRAP=1
export CARGO_BUILD_JOBS="${CARGO_BUILD_JOBS:-1}"

if ! cargo fuzz --version >/dev/null 2>&1; then
	cargo install cargo-fuzz --locked -j "$CARGO_BUILD_JOBS"
fi

mkdir -p corpus/decode artifacts/decode
# Build first, so the build is not part of the timed run.
cargo fuzz build --sanitizer "$sanitizer" decode

log="$(mktemp)"
trap 'rm -f "$log"' EXIT
start="$(date +%s)"
set +e
cargo fuzz run --sanitizer "$sanitizer" --jobs 1 decode corpus/decode -- \
	-max_total_time="$secs" -timeout=25 -print_final_stats=1 2>&1 | tee "$log"
rc="${PIPESTATUS[0]}"
set -e
end="$(date +%s)"

execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)"
files="$(find corpus/decode -type f | wc -l)"
bytes="$(find corpus/decode -type f -printf '%s\n' | awk '{ s += $1 } END { print s + 0 }')"
echo "fuzz/run.sh: sanitizer ${sanitizer}, ran $((end - start)) s (limit ${secs} s), ${execs:-unknown} executions, corpus ${files} files / ${bytes} bytes, exit ${rc}"
if [ "$rc" -ne 0 ]; then
	echo "fuzz/run.sh: the target failed; the input is in fuzz/artifacts/decode/" >&2
fi
exit "$rc"
