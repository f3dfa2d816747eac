#!/usr/bin/env bash
# Headless Chromium for the browser test (crates/vobench/tests/it/browser.rs), which loads a
# reduced reproduce run's report.html and checks its DOM, boxes, images and console:
#
#   scripts/chromium-local.sh install   installs Debian's chromium (and fonts) if missing
#   scripts/chromium-local.sh path      prints the browser's path (exit 3 when there is none)
#
# For CI (.ci/run) only: a user who only reproduces needs no browser, so scripts/setup.sh does
# not install it. Exit codes: 0 ok, 1 failure, 2 usage, 3 this machine cannot have it (not
# root, or no apt-get); the browser test then skips with a loud NOTE.
set -euo pipefail

PACKAGES=(chromium fonts-dejavu-core)
LOG="${TMPDIR:-/tmp}/vobench-chromium.apt.log"

cannot() { echo "chromium-local: $*" >&2; exit 3; }

find_browser() {
    for name in chromium chromium-browser google-chrome; do
        if command -v "$name" >/dev/null 2>&1; then command -v "$name"; return 0; fi
    done
    return 1
}

install() {
    if find_browser >/dev/null; then return 0; fi
    [ "$(id -u)" -eq 0 ] || cannot "not root: cannot install ${PACKAGES[*]}"
    command -v apt-get >/dev/null 2>&1 || cannot "no apt-get: cannot install ${PACKAGES[*]}"
    echo "chromium-local: installing ${PACKAGES[*]}"
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >"$LOG" 2>&1; then
        apt-get update >>"$LOG" 2>&1 || true
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >>"$LOG" 2>&1 \
            || { echo "chromium-local: apt-get install failed (log: $LOG)" >&2; exit 1; }
    fi
    find_browser >/dev/null || { echo "chromium-local: installed, but no chromium on PATH" >&2; exit 1; }
}

case "${1:-}" in
    install) install ;;
    path) find_browser || cannot "no chromium on PATH" ;;
    *) echo "usage: $0 install|path" >&2; exit 2 ;;
esac
