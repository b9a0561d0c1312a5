#!/usr/bin/env bash
# Runs every test of the project: the Rust workspace (unit, integration, golden images on
# Mesa lavapipe, the real window under Xvfb) and the Python training package.
# Provisions what it needs first (scripts/setup.sh --dev).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scripts/setup.sh --dev

export MIEN_REQUIRE_XVFB=1          # the window test must run, not skip
export MIEN_REQUIRE_MEDIAPIPE=1     # mien-photo's face-model tests too (setup.sh converts the models)
export ORT_DYLIB_PATH="${ORT_DYLIB_PATH:-$root/third_party/onnxruntime/lib/libonnxruntime.so.1.31.1}"
export RUST_BACKTRACE=1

echo "== cargo test (workspace)"
cargo test --workspace --all-targets --no-fail-fast
cargo test --workspace --doc

echo "== pytest (training)"
cd training
set +e
../.venv/bin/python -m pytest -q
rc=$?
set -e
# pytest exits 5 when it collected no test: that is a failure of this script too.
exit $rc
