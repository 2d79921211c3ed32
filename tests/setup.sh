#!/usr/bin/env bash
# What the integration tests need besides Rust, installed when missing
# (idempotent, quick when everything is there):
# - Debian's chromium and chromium-driver, for the dashboard's browser test;
# - target/pyenv, a Python with the official Zenoh client (`eclipse-zenoh`
#   from PyPI), for the interop tests.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x /usr/bin/chromedriver ] || [ ! -x /usr/bin/chromium ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo=sudo
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -q
  $sudo apt-get install -y -q --no-install-recommends chromium chromium-driver
fi
command -v python3 >/dev/null || { echo "python3 is needed for the interop tests" >&2; exit 1; }
env=target/pyenv
if ! "$env/bin/python" -c 'import zenoh' 2>/dev/null; then
  python3 -m venv "$env"
  "$env/bin/pip" install --quiet --disable-pip-version-check -r tests/python/requirements.txt
fi
