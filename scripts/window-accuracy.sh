#!/usr/bin/env bash
# Accuracy of each detector with and without the sliding window (issue 34), one run each, on
# the data at hand: the synthetic loop and highway (rendered here, exact ground truth), the
# shared KITTI 06 frames and the EuRoC excerpt standing still. Writes OUT/runs/ (trajectories
# and stats) and OUT/summary.{json,md} (scripts/window_accuracy_summary.py).
# KAZE takes about a second a frame on the synthetic images, so it runs on the loop (1746
# frames) only when LOOP_DETECTORS names it.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-results/window-accuracy}
SHARED=${SHARED:-../shared/data}
DETECTORS=${DETECTORS:-fast gftt orb brisk kaze}
LOOP_DETECTORS=${LOOP_DETECTORS:-fast gftt orb brisk}
JOBS=${JOBS:-2}
cargo build --release -q -p vobench
B=target/release/vobench
mkdir -p "$OUT/runs" "$OUT/cache"
for route in loop highway; do
    [ -f "$OUT/cache/$route/poses/00.txt" ] || $B synth --out "$OUT/cache/$route" --route "$route" > /dev/null
done
# One line per run: name, then the data arguments of vobench run.
{
    for det in $LOOP_DETECTORS; do echo "loop-$det --kitti $OUT/cache/loop --sequence 00 --detector $det"; done
    for det in $DETECTORS; do
        echo "highway-$det --kitti $OUT/cache/highway --sequence 00 --detector $det"
        echo "kitti06-$det --kitti $SHARED/kitti --sequence 06 --detector $det"
        echo "euroc-$det --euroc $SHARED/euroc/V1_01_easy-standing --detector $det"
    done
} | while read -r name args; do
    for backend in none window; do echo "$name-$backend $args --backend $backend"; done
done | xargs -P "$JOBS" -L 1 sh -c 'name=$0; '"$B"' run "$@" --out '"$OUT"'/runs/$name.txt --stats '"$OUT"'/runs/$name.json > '"$OUT"'/runs/$name.log 2>&1 || { echo "$name failed (see '"$OUT"'/runs/$name.log)"; exit 255; }'
python3 scripts/window_accuracy_summary.py "$OUT"
