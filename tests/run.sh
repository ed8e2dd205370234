#!/usr/bin/env bash
# The suite's test command: installs what the tests need, checks format and lints, checks that
# the core libraries know nothing of ROS, builds, and runs every test.
#   - a Python venv (.venv) with the independent peers: Cyclone DDS (wire interop);
#   - the whole Cargo workspace, tests built with optimised dependencies (see Cargo.toml).
#   - tmux for the keyboard teleop test's pseudo-terminal (apt-get, only when missing).
# Safe to re-run; needs only cargo and python3 (with venv) on the machine, and apt-get without tmux.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== Python peers (.venv) =="
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/interop/requirements.txt
export LFGP_TEST_PYTHON="$PWD/.venv/bin/python"

echo "== system tools (tmux: the keyboard teleop test's pseudo-terminal) =="
if ! command -v tmux >/dev/null 2>&1; then
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
    $sudo apt-get update -qq >/dev/null
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends tmux >/dev/null
fi
tmux -V

echo "== format and lint =="
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings

echo "== core libraries without ROS =="
bash tests/ros-free-cores.sh

echo "== build =="
cargo build --workspace --all-targets --locked

echo "== tests =="
cargo test --workspace --locked --no-fail-fast
