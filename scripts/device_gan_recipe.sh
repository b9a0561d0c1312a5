#!/usr/bin/env bash
# Train the shipped ict-gan recipe (training/mien_training/gan/recipe.py) on a device machine's GPU and pack the
# weight-averaged generator into $OUT, for the device tool's `run` (see README, "Training the GAN on a device
# machine", for the preparation here and the unpacking after). Environment:
#   OUT      the folder whose files come back (set by the device tool; required)
#   SEED     training seed (default 0); DEVICE (default cuda); THREADS (default 8)
#   RECIPE   extra arguments for `gan.recipe train` (e.g. "--steps 4000 --keep-steps 3100,3400,3700,4000")
#   MIEN_ICT_PATH  the ICT Face Model (default: .device/ict of the repository, copied there before the call)
# The corpus is built on the machine (it is too large to carry); its cache key must be the one the shipped
# bundle names, which the script prints.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../training"
: "${OUT:?set OUT to the folder whose files come back}"
export MIEN_ICT_PATH="${MIEN_ICT_PATH:-$(cd .. && pwd)/.device/ict}"
export PYTHONUNBUFFERED=1
PY="${PYTHON:-python3}"
SEED="${SEED:-0}"
DEVICE="${DEVICE:-cuda}"
THREADS="${THREADS:-8}"
if [ ! -f "$MIEN_ICT_PATH/ict_facekit_shapes.npz" ]; then
  echo "[device] no ICT Face Model at $MIEN_ICT_PATH (copy ../shared/data/ict-facekit to .device/ict and carry .device)" >&2
  exit 2
fi
"$PY" -c "import torch, sys; print('[device] torch', torch.__version__, 'cuda', torch.cuda.is_available(), torch.cuda.get_device_name(0) if torch.cuda.is_available() else '', 'python', sys.version.split()[0])"
t0=$(date +%s)
"$PY" -m mien_training.corpus.build > /tmp/corpus.json
echo "[device] corpus built in $(( $(date +%s) - t0 )) s: $("$PY" -c "import json,sys; d=json.load(open(sys.argv[1])); print(d.get('cache_path') or d.get('cache') or sorted(d)[:6])" /tmp/corpus.json)"
# shellcheck disable=SC2086
"$PY" -m mien_training.gan.recipe train --root "runs/gan/recipe_seed$SEED" --device "$DEVICE" --seed "$SEED" \
  --threads "$THREADS" --pack-dir "$OUT" $RECIPE
echo "[device] done in $(( $(date +%s) - t0 )) s"
