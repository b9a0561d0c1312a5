#!/usr/bin/env bash
# Provisions everything mien needs on a fresh clone. Idempotent: re-running is cheap.
#
#   scripts/setup.sh            runtime only: system packages for the window and Vulkan
#                               (Mesa lavapipe as a software fallback), ONNX Runtime
#   scripts/setup.sh --dev      also the test tools (Xvfb) and the Python environment
#                               for training/ (.venv, PyTorch, ONNX, pytest)
#
# ONNX Runtime: mien loads libonnxruntime.so.1.31.1 dynamically (ort's load-dynamic).
# It is taken from the official PyPI wheel onnxruntime==1.31.1 and unpacked into the
# git-ignored third_party/onnxruntime/lib/, where the app finds it by itself.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

dev=0
for arg in "$@"; do
  case "$arg" in
    --dev) dev=1 ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "setup.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done

say() { printf '[setup] %s\n' "$*" >&2; }

ORT_VERSION=1.31.1
ORT_LIB="third_party/onnxruntime/lib/libonnxruntime.so.${ORT_VERSION}"

# --- system packages (Debian/Ubuntu) ------------------------------------------------
need_pkgs=(mesa-vulkan-drivers libvulkan1 libxkbcommon-x11-0 libx11-xcb1 libxcursor1 libxrandr2 libxi6 unzip)
if [ "$dev" = 1 ]; then
  need_pkgs+=(xvfb xauth xdotool blender python3-numpy)   # window tests and the window benchmark; Blender imports exported GLBs headless
  command -v npm >/dev/null 2>&1 || need_pkgs+=(nodejs npm)   # the glTF validator
fi
missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for p in "${need_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
fi
if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    say "installing Debian packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    say "missing system packages (install them with your package manager): ${missing[*]}"
  fi
fi

# --- Rust toolchain -----------------------------------------------------------------
if ! command -v cargo >/dev/null 2>&1; then
  say "cargo not found: install Rust (https://rustup.rs), version 1.95 or newer"
  exit 1
fi

# --- ONNX Runtime shared library ----------------------------------------------------
if [ ! -f "$ORT_LIB" ]; then
  py="$(command -v python3 || true)"
  [ -n "$py" ] || { say "python3 (with pip) is needed to fetch ONNX Runtime"; exit 1; }
  wheels=".cache/wheels"
  mkdir -p "$wheels" third_party/onnxruntime/lib
  say "fetching onnxruntime==${ORT_VERSION} wheel for libonnxruntime"
  "$py" -m pip download --quiet --no-deps --only-binary=:all: \
    -d "$wheels" "onnxruntime==${ORT_VERSION}"
  whl="$(ls "$wheels"/onnxruntime-"${ORT_VERSION}"-*.whl | head -n 1)"
  "$py" - "$whl" third_party/onnxruntime/lib <<'PY'
import sys, zipfile, os
whl, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(whl) as z:
    names = [n for n in z.namelist() if n.startswith("onnxruntime/capi/") and ".so" in os.path.basename(n)
             and os.path.basename(n).startswith("libonnxruntime")]
    if not names:
        sys.exit(f"no libonnxruntime in {whl}")
    for n in names:
        with z.open(n) as src, open(os.path.join(dest, os.path.basename(n)), "wb") as dst:
            dst.write(src.read())
        print(os.path.basename(n))
PY
  [ -f "$ORT_LIB" ] || { say "extraction did not produce $ORT_LIB"; exit 1; }
  ln -sf "libonnxruntime.so.${ORT_VERSION}" third_party/onnxruntime/lib/libonnxruntime.so
  say "ONNX Runtime ready: $ORT_LIB"
fi

# --- Python environment for training/ and its tests ----------------------------------
if [ "$dev" = 1 ]; then
  stamp=".venv/.requirements.sha1"
  want="$(sha1sum training/requirements.txt | cut -c1-40)"
  if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    say "creating .venv and installing training/requirements.txt (PyTorch is large; first run takes minutes)"
    [ -x .venv/bin/python ] || python3 -m venv .venv
    .venv/bin/python -m pip install --quiet --upgrade pip
    .venv/bin/python -m pip install --quiet -r training/requirements.txt
    echo "$want" > "$stamp"
  fi
  # Khronos glTF validator (pinned in tools/gltf-validator/package-lock.json).
  if [ ! -d tools/gltf-validator/node_modules/gltf-validator ]; then
    if command -v npm >/dev/null 2>&1; then
      say "installing the Khronos glTF validator (npm ci)"
      npm ci --silent --no-audit --no-fund --prefix tools/gltf-validator >/dev/null
    else
      say "npm not found: the glTF export tests need Node.js and npm"
    fi
  fi
fi
say "done"
