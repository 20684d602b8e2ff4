#!/usr/bin/env bash
# Creates (idempotently) the Python venv target/pyref holding the reference software the
# tests cross-check against (.ci/pyref-requirements.txt). Prints the interpreter's path on
# the last line. Tests find it through NORTHFINDER_PYTHON, which .ci/run exports; a test
# whose reference is missing prints "skipped: ..." and returns.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/pyref
req=.ci/pyref-requirements.txt
stamp="$venv/.requirements"
if [[ -x "$venv/bin/python" ]] && cmp -s "$req" "$stamp"; then
    echo "pyref: $venv up to date"
else
    python3 -m venv "$venv"
    # shellcheck disable=SC2046 # one pip install of every pinned package in the file
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
        $(grep -v '^#' "$req")
    cp "$req" "$stamp"
    echo "pyref: installed $(grep -v '^#' "$req")"
fi
echo "$PWD/$venv/bin/python"
