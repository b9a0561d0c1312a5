#!/usr/bin/env bash
# Runs each mesh-loader fuzz target for SECONDS (default 600) with small seed corpora.
#   scripts/fuzz.sh [SECONDS] [TARGET...]
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root/fuzz"
secs="${1:-600}"; shift || true
targets=("$@"); [ "${#targets[@]}" -gt 0 ] || targets=(load_obj load_ply load_glb)

mkdir -p corpus/load_obj corpus/load_ply corpus/load_glb
printf 'v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1 3 4 2\n' > corpus/load_obj/quad.obj
printf 'ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 9 9 9\n4 0 1 2 3\n' > corpus/load_ply/quad_ascii.ply
{ printf 'ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n';
  printf '\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x80\x3f\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x80\x3f\x00\x00\x00\x00';
  printf '\x03\x00\x00\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00'; } > corpus/load_ply/tri_le.ply
# Any GLB the tests have written or the repository ships seeds the GLB corpus.
find "$root/crates" "$root/tests" "$root/assets" -name '*.glb' -size -256k 2>/dev/null | head -n 20 | xargs -r -I{} cp {} corpus/load_glb/ || true
[ -n "$(ls corpus/load_glb)" ] || printf 'glTF\x02\x00\x00\x00\x0c\x00\x00\x00' > corpus/load_glb/header_only.glb

for t in "${targets[@]}"; do
  echo "== fuzz $t for ${secs}s"
  cargo +nightly fuzz run "$t" "corpus/$t" -- -max_total_time="$secs" -rss_limit_mb=2048 -max_len=65536 -timeout=10 2>&1 | tail -n 5
done
