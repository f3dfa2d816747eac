#!/usr/bin/env bash
# Peak memory of `vobench run` against sequence length, on a generated sequence (issue 10:
# a full-length KITTI sequence, 4541 frames, must run in bounded memory).
#   scripts/bench-memory.sh [FRAMES_LONG=4541] [FRAMES_SHORT=500] [DIR=target/bench-memory]
set -euo pipefail
cd "$(dirname "$0")/.."
long=${1:-4541}
short=${2:-500}
dir=${3:-target/bench-memory}
cargo build --release -p vobench
bin=target/release/vobench
if [ ! -f "$dir/sequences/00/image_1/$(printf %06d $((long - 1))).png" ]; then
  "$bin" synth --out "$dir" --frames "$long"
fi
for n in "$short" "$long"; do
  "$bin" run --kitti "$dir" --sequence 00 --last $((n - 1)) --detector fast \
    --out "$dir/run_$n.txt" --stats "$dir/run_$n.json" | grep -E "^(frames|memory)"
done
