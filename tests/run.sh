#!/usr/bin/env bash
# The suite's test command: installs what the tests need, checks formatting, checks that the core
# libraries know nothing of ROS, builds with clippy's lints as errors, and runs every test.
#   - a Python venv (.venv) with the independent peers: Cyclone DDS (wire interop);
#   - the whole Cargo workspace, tests built with optimised dependencies (see Cargo.toml).
#   - tmux for the keyboard teleop test's pseudo-terminal (apt-get, only when missing).
# Safe to re-run; needs only cargo and python3 (with venv) on the machine, and apt-get without tmux.
set -euo pipefail
cd "$(dirname "$0")/.."
# Each stage names itself with the seconds since the start, so slow stages show in CI logs.
stage() { echo "== $1 (at ${SECONDS} s) =="; }

stage "Python peers (.venv)"
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/interop/requirements.txt
export LFGP_TEST_PYTHON="$PWD/.venv/bin/python"

stage "system tools (tmux: the keyboard teleop test's pseudo-terminal)"
if ! command -v tmux >/dev/null 2>&1; then
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
    $sudo apt-get update -qq >/dev/null
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends tmux >/dev/null
fi
tmux -V

stage "format"
cargo fmt --all --check

stage "core libraries without ROS"
bash tests/ros-free-cores.sh

# Lints: the checks of `cargo clippy --workspace --all-targets -- -D warnings`, run inside the
# build itself. `cargo clippy` is `cargo check` with clippy-driver as the compiler of the
# workspace's own crates; giving the build that same wrapper lints the same targets with the same
# lints in one pass, instead of type-checking every dependency a second time in check mode
# (about 4 minutes on 2 cores). A lint makes the build, and so this script, fail.
RUSTC_WORKSPACE_WRAPPER="$(command -v clippy-driver)" || { echo "clippy-driver not found: the toolchain needs its clippy component" >&2; exit 1; }
CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
export RUSTC_WORKSPACE_WRAPPER CLIPPY_ARGS

stage "build and lint"
cargo build --workspace --all-targets --locked

stage "tests"
cargo test --workspace --locked --no-fail-fast
