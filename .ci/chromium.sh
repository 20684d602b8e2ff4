#!/usr/bin/env bash
# Installs Debian's chromium (for the headless render test of the HTML hole report) when it
# is missing. Prints the browser's path on the last line, or "skipped: <why>" and exits 0
# when the install itself is impossible (no apt-get, no root, no registry).
set -uo pipefail
for b in chromium chromium-browser; do
    if command -v "$b" >/dev/null 2>&1; then
        command -v "$b"
        exit 0
    fi
done
if ! command -v apt-get >/dev/null 2>&1; then
    echo "skipped: no apt-get to install chromium"
    exit 0
fi
if [[ $(id -u) -ne 0 ]]; then
    echo "skipped: not root, cannot apt-get install chromium"
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
if ! apt-get update -qq >/dev/null || ! apt-get install -y -qq --no-install-recommends chromium >/dev/null; then
    echo "skipped: apt-get install chromium failed"
    exit 0
fi
command -v chromium
