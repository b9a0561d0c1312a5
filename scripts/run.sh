#!/usr/bin/env bash
# Provision (first run only), build and start the mien editor. Arguments go to `mien`
# (e.g. `scripts/run.sh scan.ply --units cm`, `scripts/run.sh list ict-mae`).
# The binary is target/release/mien (or $CARGO_TARGET_DIR/release/mien): run it directly
# next time, or put `mien` on the PATH with `cargo install --path crates/mien-app`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
echo "[run] building mien (release; the first build takes several minutes)" >&2
cargo build --release -p mien-app --bin mien
target_dir="${CARGO_TARGET_DIR:-target}"
case "$target_dir" in /*) ;; *) target_dir="$root/$target_dir" ;; esac
bin="$target_dir/release/mien"
echo "[run] starting $bin (next time run it directly, or: cargo install --path crates/mien-app)" >&2
exec "$bin" "$@"
