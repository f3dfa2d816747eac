#!/usr/bin/env bash
# Installs what a fresh Debian 12 machine lacks to build, test and run vobench. Idempotent:
# a second run installs nothing and finishes in seconds.
set -euo pipefail

# OpenCV 4.6 for the `opencv` crate (which needs clang/libclang to generate its bindings),
# fontconfig and a font for plotters' text, pkg-config to find them.
APT_PACKAGES=(libopencv-dev clang libclang-dev libfontconfig1-dev fonts-dejavu-core pkg-config)

as_root() {
    if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

missing=()
for pkg in "${APT_PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$pkg")
    fi
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing ${missing[*]}"
    as_root apt-get update
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing[@]}"
else
    echo "setup: system packages present"
fi

if ! command -v cargo >/dev/null 2>&1; then
    echo "setup: cargo not found; install Rust stable (https://rustup.rs) and run again" >&2
    exit 1
fi
echo "setup: done"
