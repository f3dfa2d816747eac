#!/usr/bin/env bash
# ffmpeg for the video test of `vobench run --viz-video` (crates/vobench/tests/it/viz.rs), which
# encodes the per-frame pictures as H.264 and counts the MP4's frames with ffprobe:
#
#   scripts/ffmpeg-local.sh install   installs Debian's ffmpeg if missing
#   scripts/ffmpeg-local.sh path      prints ffmpeg's path (exit 3 when there is none)
#
# For CI (.ci/run) only: --viz-video is optional, so scripts/setup.sh does not install it.
# Exit codes: 0 ok, 1 failure, 2 usage, 3 this machine cannot have it (not root, or no
# apt-get); the video test then skips with a loud NOTE.
set -euo pipefail

PACKAGES=(ffmpeg)
LOG="${TMPDIR:-/tmp}/vobench-ffmpeg.apt.log"

cannot() { echo "ffmpeg-local: $*" >&2; exit 3; }

find_ffmpeg() {
    command -v ffmpeg >/dev/null 2>&1 && command -v ffprobe >/dev/null 2>&1 && command -v ffmpeg
}

install() {
    if find_ffmpeg >/dev/null; then return 0; fi
    [ "$(id -u)" -eq 0 ] || cannot "not root: cannot install ${PACKAGES[*]}"
    command -v apt-get >/dev/null 2>&1 || cannot "no apt-get: cannot install ${PACKAGES[*]}"
    echo "ffmpeg-local: installing ${PACKAGES[*]}"
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >"$LOG" 2>&1; then
        apt-get update >>"$LOG" 2>&1 || true
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >>"$LOG" 2>&1 \
            || { echo "ffmpeg-local: apt-get install failed (log: $LOG)" >&2; exit 1; }
    fi
    find_ffmpeg >/dev/null || { echo "ffmpeg-local: installed, but no ffmpeg/ffprobe on PATH" >&2; exit 1; }
}

case "${1:-}" in
    install) install ;;
    path) find_ffmpeg || cannot "no ffmpeg on PATH" ;;
    *) echo "usage: $0 install|path" >&2; exit 2 ;;
esac
