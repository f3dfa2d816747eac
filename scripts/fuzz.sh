#!/usr/bin/env bash
# Fuzzes every parser target of crates/vo-fuzz with libFuzzer for SECONDS each (default 60).
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]
#
# Works on the stable toolchain: RUSTC_BOOTSTRAP=1 lets stable rustc take the -Z flags that
# cargo-fuzz passes, and `-s none` skips AddressSanitizer (the parsers are safe Rust, so a
# sanitizer finds nothing that a panic would not). Each run is bounded in memory (-rss_limit_mb,
# and -malloc_limit_mb so a single huge allocation from a tiny input is a failure), input size
# (-max_len) and time per input (-timeout). New inputs go to target/fuzz-corpus/TARGET; the
# committed seeds in crates/vo-fuzz/seeds/TARGET are read, never written. A failing input is
# saved under target/fuzz-artifacts/TARGET and the script exits non-zero: add it to the
# parser's unit tests once fixed (under `cfg(fuzzing)` the png crate skips CRC checks, so fix a
# PNG input's CRCs before it reproduces in a normal build).
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_PER_TARGET=${1:-60}
shift || true
FUZZ_DIR=crates/vo-fuzz
CARGO_FUZZ_VERSION=0.13.2
RSS_LIMIT_MB=2048
MALLOC_LIMIT_MB=300
MAX_LEN=16384
TIMEOUT_S=10

if ! cargo fuzz --version 2>/dev/null | grep -q "$CARGO_FUZZ_VERSION"; then
    echo "fuzz: installing cargo-fuzz $CARGO_FUZZ_VERSION"
    cargo install cargo-fuzz --version "$CARGO_FUZZ_VERSION" --locked
fi

if [ $# -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo fuzz list --fuzz-dir "$FUZZ_DIR")
fi

export RUSTC_BOOTSTRAP=1
# libfuzzer-sys compiles libFuzzer (C++); setup.sh installs clang, which serves where no c++ is.
if ! command -v c++ >/dev/null 2>&1 && command -v clang++ >/dev/null 2>&1; then
    export CXX=clang++
fi
# One build for all targets, so the per-target time is fuzzing only.
cargo fuzz build --fuzz-dir "$FUZZ_DIR" -s none -O

status=0
for t in "${targets[@]}"; do
    corpus="target/fuzz-corpus/$t"
    artifacts="target/fuzz-artifacts/$t/"
    mkdir -p "$corpus" "$artifacts"
    echo "fuzz: $t for ${SECONDS_PER_TARGET} s"
    if ! cargo fuzz run --fuzz-dir "$FUZZ_DIR" -s none -O "$t" "$corpus" "$FUZZ_DIR/seeds/$t" -- \
        -max_total_time="$SECONDS_PER_TARGET" -rss_limit_mb="$RSS_LIMIT_MB" \
        -malloc_limit_mb="$MALLOC_LIMIT_MB" -max_len="$MAX_LEN" -timeout="$TIMEOUT_S" \
        -artifact_prefix="$artifacts" -print_final_stats=1 >"target/fuzz-$t.log" 2>&1; then
        echo "fuzz: $t FAILED; see target/fuzz-$t.log and the input in $artifacts" >&2
        tail -n 30 "target/fuzz-$t.log" >&2
        status=1
    else
        grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "target/fuzz-$t.log" | tr '\n' ' '
        echo
    fi
done
exit $status
