#!/usr/bin/env bash
# What the tests need besides Rust, installed when missing (idempotent,
# quick when everything is there):
# - cargo-nextest, the test runner of the README's test command (from
#   crates.io, built from source: about 4 minutes on 2 cores, once);
# - Debian's chromium and chromium-driver, for the dashboard's browser test,
#   postgresql, whose binaries the failover test starts a private cluster
#   with, and iproute2 and nftables, with which the hosts test makes its
#   network namespaces and their packet loss (with sudo only when not
#   root);
# - target/pyenv, a Python with the official Zenoh client (`eclipse-zenoh`),
#   schemathesis and rosbags, from PyPI (tests/python/requirements.txt), for
#   the interoperability, API-conformance and ROS 2 message tests.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! cargo nextest --version >/dev/null 2>&1; then
  echo "installing cargo-nextest" >&2
  cargo install cargo-nextest --locked
fi
if [ ! -x /usr/bin/chromedriver ] || [ ! -x /usr/bin/chromium ] || ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 \
    || ! command -v nft >/dev/null || ! command -v ip >/dev/null; then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "installing chromium needs root or sudo" >&2; exit 1; }
    sudo=sudo
  fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -q
  $sudo apt-get install -y -q --no-install-recommends chromium chromium-driver postgresql iproute2 nftables
fi
command -v python3 >/dev/null || { echo "python3 is needed for the interop tests" >&2; exit 1; }
env=target/pyenv
# Installed once per version of the requirements (a copy is kept beside).
if ! cmp -s tests/python/requirements.txt "$env/requirements.txt"; then
  python3 -m venv "$env"
  "$env/bin/pip" install --quiet --disable-pip-version-check -r tests/python/requirements.txt
  cp tests/python/requirements.txt "$env/requirements.txt"
fi
