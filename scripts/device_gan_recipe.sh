#!/usr/bin/env bash
# Train the shipped ict-gan recipe (training/mien_training/gan/recipe.py) on a device machine's GPU and pack the
# weight-averaged generator into $OUT, for the device tool's `run` (see README, "Training the GAN on a device
# machine", for the preparation here and the unpacking after). Environment:
#   OUT      the folder whose files come back (set by the device tool; required)
#   SEED     training seed (default 0); DEVICE (default cuda); THREADS (default 8)
#   RECIPE   extra arguments for `gan.recipe train` (e.g. "--steps 4000 --keep-steps 3100,3400,3700,4000")
#   MIEN_ICT_PATH  the ICT Face Model (default: .device/ict of the repository, copied there before the call)
#   BUDGET   seconds from the script's start after which no training step starts (default 540, inside the
#            tool's 600 s a call; 0: none). When it stops the training, the checkpoint is saved, nothing is
#            packed and the script exits 3: the same call again (on the still-warm machine, whose ignored
#            training/runs and corpus cache stay between calls) continues it and packs at the end.
# The corpus is built on the machine (it is too large to carry); its cache key must be the one the shipped
# bundle names, which the script prints.
set -euo pipefail
t0=$(date +%s)
cd "$(dirname "${BASH_SOURCE[0]}")/../training"
: "${OUT:?set OUT to the folder whose files come back}"
export MIEN_ICT_PATH="${MIEN_ICT_PATH:-$(cd .. && pwd)/.device/ict}"
export PYTHONUNBUFFERED=1
PY="${PYTHON:-python3}"
SEED="${SEED:-0}"
DEVICE="${DEVICE:-cuda}"
THREADS="${THREADS:-8}"
BUDGET="${BUDGET:-540}"
RECIPE="${RECIPE:-}"
if [ ! -f "$MIEN_ICT_PATH/ict_facekit_shapes.npz" ]; then
  echo "[device] no ICT Face Model at $MIEN_ICT_PATH (copy ../shared/data/ict-facekit to .device/ict and carry .device)" >&2
  exit 2
fi
"$PY" -c "import torch, sys; print('[device] torch', torch.__version__, 'cuda', torch.cuda.is_available(), torch.cuda.get_device_name(0) if torch.cuda.is_available() else '', 'python', sys.version.split()[0])"
corpus_json="$(mktemp)"
"$PY" -m mien_training.corpus.build > "$corpus_json"
echo "[device] corpus built in $(( $(date +%s) - t0 )) s: $("$PY" -c "import json,sys; d=json.load(open(sys.argv[1])); print(d.get('cache_path') or d.get('cache') or sorted(d)[:6])" "$corpus_json")"
budget_args=()
if [ "$BUDGET" != 0 ]; then
  left=$(( BUDGET - ($(date +%s) - t0) ))
  budget_args=(--time-budget-s "$(( left > 0 ? left : 0 ))")
fi
rc=0
# shellcheck disable=SC2086
"$PY" -m mien_training.gan.recipe train --root "runs/gan/recipe_seed$SEED" --device "$DEVICE" --seed "$SEED" \
  --threads "$THREADS" --pack-dir "$OUT" "${budget_args[@]}" $RECIPE || rc=$?
if [ "$rc" = 3 ]; then
  echo "[device] stopped by BUDGET=$BUDGET after $(( $(date +%s) - t0 )) s with its checkpoint saved: call again to continue"
  exit 3
fi
[ "$rc" = 0 ] || exit "$rc"
echo "[device] done in $(( $(date +%s) - t0 )) s"
