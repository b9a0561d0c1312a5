#!/usr/bin/env bash
# Provision (first run only) and start the mien editor. Arguments go to `mien`
# (e.g. `scripts/run.sh scan.ply --units cm`).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
exec cargo run --release --quiet -p mien-app --bin mien -- "$@"
