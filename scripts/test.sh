#!/usr/bin/env bash
# Runs every test of the project on a fresh machine: formatting and lints, the Rust tests, and
# the Python cross-checks (URDF parsers, MuJoCo) against the release binary.
# Everything is built once, in the release profile, so the tests and the binary share one build.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== format and lints"
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --release -- -D warnings

echo "== Rust tests (release)"
cargo test --workspace --release

echo "== release binary"
# cargo test has built it (the integration tests run it): the same build, no second one.
test -x target/release/robossis || cargo build --release --bins

echo "== Python environment (.venv)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt

echo "== Python cross-checks (URDF parsers, imaging, recordings; the twin against MuJoCo)"
# -s: the MuJoCo cross-check prints its agreement figures and the engines' speed ratio.
ROBOSSIS_BIN="$PWD/target/release/robossis" .venv/bin/python -m pytest tests/python tests/mujoco -q -s
