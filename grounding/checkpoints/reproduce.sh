#!/usr/bin/env bash
# Rebuild the offline default grounder `hifics-sim` from scratch on a CPU machine.
# Every step resumes where it stopped when rerun (export skips finished scenes, training reads its state).
set -euo pipefail
DATA="${1:-data/hifics_v1}"
RUNS="${2:-runs}"
HERE="$(cd "$(dirname "$0")" && pwd)"

# 1. Referring-segmentation data: 150 scenes per level (120 train / 15 val / 15 test), levels 1-3.
hifics-sim export-dataset --out "$DATA" --levels 1 2 3 --scenes 150

# 2. The small CLIP backbone, contrastively trained on isolated-object renders.
hifics-sim pretrain-clip --data "$DATA" --out "$RUNS/clip" --steps 300 --batch-size 48 --resume

# 3. The HiFi-CS decoder on the frozen backbone (FiLM before every block), then the ablation.
python -c "import json; from grounding.pretrain_clip import SIM_CLIP_CONFIG as c; print(json.dumps(c))" > "$RUNS/clip/config.json"
for film in every first; do
  hifics-sim train-grounder --data "$DATA" --out "$RUNS/decoder_$film" --film "$film" \
    --arch hifics-sim-clip --model-config "$RUNS/clip/config.json" --pretrained "$RUNS/clip/clip.safetensors" \
    --extract-layers 0,1,2,3 --input-size 320 --reduce-dim 64 --ff-dim 256 --dropout 0.1 \
    --steps 1500 --batch-size 32 --lr 1e-3 --warmup 50 --include-backbone --half \
    $( [[ -f "$RUNS/decoder_$film/train_state.pt" ]] && echo --resume )
done
cp "$RUNS/decoder_every/hifics.safetensors" "$HERE/hifics-sim.safetensors"
