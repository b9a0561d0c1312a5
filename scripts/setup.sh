#!/usr/bin/env bash
# Provisions everything mien needs on a fresh clone. Idempotent: re-running is cheap.
#
#   scripts/setup.sh            runtime only: system packages for the window and Vulkan
#                               (Mesa lavapipe as a software fallback), ONNX Runtime,
#                               the MediaPipe face models (third_party/mediapipe/)
#   scripts/setup.sh --dev      also the test tools (Xvfb) and the Python environment
#                               for training/ (.venv, PyTorch, ONNX, pytest)
#
# ONNX Runtime: mien loads libonnxruntime.so.1.31.1 dynamically (ort's load-dynamic).
# It is taken from the official PyPI wheel onnxruntime==1.31.1 and unpacked into the
# git-ignored third_party/onnxruntime/lib/, where the app finds it by itself.
#
# MediaPipe face models: face_detection_short_range.onnx and face_landmark.onnx in the
# git-ignored third_party/mediapipe/, converted from the TFLite files of the PyPI wheel
# mediapipe==0.10.14 (a throwaway venv with tensorflow-cpu and tf2onnx, deleted after).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

dev=0
for arg in "$@"; do
  case "$arg" in
    --dev) dev=1 ;;
    -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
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

# --- MediaPipe face detector and face landmarker (ONNX) ------------------------------
# mien-photo runs Google MediaPipe's BlazeFace short-range detector and its 468-point face
# landmark model. Both ship as TFLite files inside the PyPI wheel mediapipe==0.10.14; they
# are converted once to ONNX with tf2onnx in a throwaway venv (~1.6 GB, deleted after) and
# kept in the git-ignored third_party/mediapipe/. Re-running skips all of it.
MP_VERSION=0.10.14
MP_DIR="third_party/mediapipe"
MP_MODELS=(face_detection_short_range face_landmark)
MP_WANT="mediapipe==${MP_VERSION} tf2onnx==1.17.* tensorflow-cpu==2.21.* opset=13"
mp_ready=1
for m in "${MP_MODELS[@]}"; do [ -f "$MP_DIR/$m.onnx" ] || mp_ready=0; done
[ "$(cat "$MP_DIR/.stamp" 2>/dev/null)" = "$MP_WANT" ] || mp_ready=0
if [ "$mp_ready" = 0 ]; then
  py="$(command -v python3 || true)"
  [ -n "$py" ] || { say "python3 (with pip and venv) is needed to fetch the MediaPipe models"; exit 1; }
  mp_start=$SECONDS
  work="$MP_DIR/.work"
  venv="$MP_DIR/.convert-venv"
  mp_cleanup() { rm -rf "$root/$MP_DIR/.work" "$root/$MP_DIR/.convert-venv"; }
  trap mp_cleanup EXIT
  rm -rf "$work" "$venv"
  mkdir -p "$work"
  say "fetching the mediapipe==${MP_VERSION} wheel (~35 MB) for its face models"
  if ! "$py" -m pip download --quiet --no-deps --only-binary=:all: --disable-pip-version-check \
      -d "$work" "mediapipe==${MP_VERSION}" 2>"$work/pip.log"; then
    # No wheel for this interpreter: any manylinux x86_64 wheel holds the same .tflite files.
    say "no mediapipe wheel for $("$py" -V 2>&1); taking the CPython 3.11 manylinux one"
    "$py" -m pip download --quiet --no-deps --only-binary=:all: --disable-pip-version-check \
      --python-version 3.11 --implementation cp --abi cp311 --platform manylinux_2_17_x86_64 \
      -d "$work" "mediapipe==${MP_VERSION}"
  fi
  whl="$(ls "$work"/mediapipe-"${MP_VERSION}"-*.whl | head -n 1)"
  "$py" - "$whl" "$work" <<'PY'
import sys, zipfile, os
whl, dest = sys.argv[1], sys.argv[2]
want = {
    "mediapipe/modules/face_detection/face_detection_short_range.tflite": "face_detection_short_range.tflite",
    "mediapipe/modules/face_landmark/face_landmark.tflite": "face_landmark.tflite",
}
with zipfile.ZipFile(whl) as z:
    names = set(z.namelist())
    lic = [n for n in names if n.endswith(".dist-info/LICENSE")]
    missing = [n for n in want if n not in names]
    if missing or not lic:
        sys.exit(f"{whl} lacks {missing or 'its LICENSE'}")
    for n, out in list(want.items()) + [(lic[0], "LICENSE.apache-2.0")]:
        with z.open(n) as src, open(os.path.join(dest, out), "wb") as dst:
            dst.write(src.read())
PY
  rm -f "$whl"
  say "converting the TFLite models to ONNX (throwaway venv with tensorflow-cpu and tf2onnx; takes minutes)"
  "$py" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --no-cache-dir --disable-pip-version-check \
    "tf2onnx==1.17.*" "tensorflow-cpu==2.21.*"
  venv_size="$(du -sh "$venv" | cut -f1)"
  for m in "${MP_MODELS[@]}"; do
    if ! TF_CPP_MIN_LOG_LEVEL=2 CUDA_VISIBLE_DEVICES="" "$venv/bin/python" -m tf2onnx.convert \
        --tflite "$work/$m.tflite" --output "$work/$m.onnx" --opset 13 >"$work/$m.log" 2>&1; then
      tail -n 20 "$work/$m.log" >&2
      say "converting $m.tflite failed"; exit 1
    fi
  done
  # The shapes mien-photo relies on (it finds the outputs by shape, not by name).
  "$venv/bin/python" - "$work" <<'PY'
import sys, onnx
work = sys.argv[1]
def dims(v):
    return [d.dim_value for d in v.type.tensor_type.shape.dim]
expect = {
    "face_detection_short_range": ([[1, 128, 128, 3]], sorted([[1, 896, 16], [1, 896, 1]])),
    "face_landmark": ([[1, 192, 192, 3]], sorted([[1, 1, 1, 1404], [1, 1, 1, 1]])),
}
for m, (ins, outs) in expect.items():
    g = onnx.load(f"{work}/{m}.onnx").graph
    got_in = [dims(i) for i in g.input]
    got_out = sorted(dims(o) for o in g.output)
    if got_in != ins or got_out != outs:
        sys.exit(f"{m}.onnx: inputs {got_in}, outputs {got_out}; expected {ins}, {outs}")
PY
  mkdir -p "$MP_DIR"
  for m in "${MP_MODELS[@]}"; do mv -f "$work/$m.onnx" "$MP_DIR/$m.onnx"; done
  {
    echo "Google MediaPipe ${MP_VERSION} face models, converted to ONNX by mien's scripts/setup.sh."
    echo
    echo "face_detection_short_range.onnx and face_landmark.onnx are converted (tf2onnx 1.17, opset 13)"
    echo "from mediapipe/modules/face_detection/face_detection_short_range.tflite and"
    echo "mediapipe/modules/face_landmark/face_landmark.tflite in the PyPI wheel mediapipe==${MP_VERSION}."
    echo "Copyright The MediaPipe Authors (Google LLC). Licensed under the Apache License,"
    echo "Version 2.0; the licence text, as shipped in the wheel, follows."
    echo
    cat "$work/LICENSE.apache-2.0"
  } >"$MP_DIR/LICENSE"
  cat >"$MP_DIR/README.md" <<MD
# MediaPipe face models (generated, git-ignored)

Written by \`scripts/setup.sh\`; delete this folder and re-run it to rebuild. Used by
\`crates/mien-photo\` (see \`docs/photo-landmarks.md\`).

| file | from (wheel mediapipe==${MP_VERSION}) | input | outputs |
|---|---|---|---|
| face_detection_short_range.onnx | mediapipe/modules/face_detection/face_detection_short_range.tflite | [1,128,128,3] RGB in [-1,1] | regressors [1,896,16], classificators [1,896,1] (logits) |
| face_landmark.onnx | mediapipe/modules/face_landmark/face_landmark.tflite | [1,192,192,3] RGB in [0,1] | [1,1,1,1404] (468 x, y, z in input pixels), [1,1,1,1] face-presence logit |

Converted with tf2onnx 1.17 (TensorFlow 2.21, opset 13). Licence: Apache-2.0, see LICENSE.
MD
  echo "$MP_WANT" >"$MP_DIR/.stamp"
  mp_cleanup
  trap - EXIT
  say "MediaPipe face models ready in $MP_DIR ($((SECONDS - mp_start)) s; the conversion venv took $venv_size)"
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
