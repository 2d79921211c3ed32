#!/usr/bin/env bash
# The Python used by the interop tests: a virtual environment in
# target/pyenv with the official Zenoh client (`eclipse-zenoh` from PyPI).
# Idempotent: does nothing when it is already there.
set -euo pipefail
cd "$(dirname "$0")/../.."
env=target/pyenv
if ! "$env/bin/python" -c 'import zenoh' 2>/dev/null; then
  python3 -m venv "$env"
  "$env/bin/pip" install --quiet --disable-pip-version-check -r tests/python/requirements.txt
fi
