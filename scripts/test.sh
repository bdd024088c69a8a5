#!/usr/bin/env bash
# Runs every test of the project on a fresh machine: formatting and lints, the Rust tests, and
# the Python tests (URDF parsers, MuJoCo, gVirtualXray, Slurm, the HTML reports in Chromium)
# against the release binary. Everything is built once, in the release profile, so the tests and
# the binary share one build. The Debian packages and the Python environment are installed in
# the background while Rust builds (that is network and disk, the build is the two cores).
set -euo pipefail
cd "$(dirname "$0")/.."

# gVXR renders through EGL on Mesa; the Slurm test starts a single-node cluster (slurmctld,
# slurmd, munged) on 127.0.0.1; the HTML reports are opened in headless Chromium.
PACKAGES="libegl1 libgl1-mesa-dri libxcb-res0 libxcb-ewmh2 libxcb-composite0 libxcb-xinerama0 libxcb-keysyms1 libxcb-icccm4 slurm-wlm munge chromium chromium-driver"

setup_environment() {
  echo "== Debian packages: gVirtualXray's libraries (headless EGL on Mesa), Slurm and munge, Chromium"
  local missing="" pkg
  for pkg in $PACKAGES; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing="$missing $pkg"
  done
  if [ -n "$missing" ]; then
    echo "installing:$missing"
    local sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq $missing >/dev/null
  fi
  echo "== Python environment (.venv)"
  if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
  fi
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
}

setup_log="$(mktemp)"
setup_environment >"$setup_log" 2>&1 &
setup_pid=$!
trap 'kill "$setup_pid" 2>/dev/null || true; rm -f "$setup_log"' EXIT

echo "== format"
cargo fmt --all -- --check

# The lints run inside the release build: clippy-driver wraps the compiler for the workspace's
# own crates only (as `cargo clippy` runs it, but building instead of checking), so the
# dependencies are compiled once, for the tests, and not a second time for a check-only lint
# pass (that pass was 7 of CI's 41 minutes). Every target is built (`--all-targets`: the
# benches too), with every warning an error; the same environment stays set for the test run so
# that nothing is rebuilt. (A workspace crate built here differs from `cargo build --release`'s
# only in MIR optimisation, which clippy turns off for its analysis; LLVM's optimisation is the
# same.) `cargo clippy --workspace --all-targets --release -- -D warnings` is the same check.
echo "== Rust build with the lints (release, every target)"
clippy_driver="$(command -v clippy-driver || true)"
if [ -z "$clippy_driver" ]; then
  echo "error: clippy-driver is not on the PATH: install clippy (rustup component add clippy)" >&2
  exit 3
fi
export RUSTC_WORKSPACE_WRAPPER="$clippy_driver"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
cargo test --workspace --release --all-targets --no-run

echo "== Rust tests (release)"
cargo test --workspace --release

echo "== release binary"
# cargo test has built it (the integration tests run it): the same build, no second one.
test -x target/release/robossis || cargo build --release --bins

status=0
wait "$setup_pid" || status=$?
cat "$setup_log"
if [ "$status" -ne 0 ]; then
  echo "error: the test environment could not be set up (exit $status; its log is above)" >&2
  exit 3
fi

echo "== Python tests (URDF parsers, imaging, recordings; the twin against MuJoCo; the renderer against gVirtualXray; sweeps on Slurm; the HTML reports in Chromium)"
# -s: the MuJoCo and gVXR cross-checks print their agreement figures.
ROBOSSIS_BIN="$PWD/target/release/robossis" .venv/bin/python -m pytest tests/python tests/mujoco tests/gvxr tests/slurm tests/html -q -s
