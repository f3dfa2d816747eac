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
# evo (PyPI), the trajectory-evaluation tool the metrics tests cross-check against, in a
# project-local virtual environment. Without python3 the cross-check tests skip loudly.
EVO_VERSION=1.38.1
VENV="$(cd "$(dirname "$0")/.." && pwd)/.venv"
if ! command -v python3 >/dev/null 2>&1; then
    echo "setup: python3 not found; evo is not installed and the evo cross-check tests will skip" >&2
elif [ -x "$VENV/bin/evo_ape" ] && [ "$("$VENV/bin/python" -c 'import evo; print(evo.__version__)' 2>/dev/null)" = "v$EVO_VERSION" ]; then
    echo "setup: evo $EVO_VERSION present"
else
    echo "setup: installing evo $EVO_VERSION into $VENV"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "evo==$EVO_VERSION"
fi
echo "setup: done"
