#!/usr/bin/env bash
# The surround ablation of RGBD-SHG-SIDENet (docs/models.md, "Ablations"): train each arm of
# configs/train/ablation/ (1250 steps each, one CPU thread), then measure each through the full pipeline
# on the synthetic validation split (for choosing) and, once chosen, on the test split and Motorcycle.
# Resumable: an arm whose run folder has finished is skipped by the trainer's --resume.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
ARMS=${ARMS:-"conv_gt lite0_imagenet_gt conv_sgbm lite0_imagenet_sgbm lite0_imagenet_direct
  lite0_imagenet_gt_full lite0_imagenet_sgbm_full lite0_imagenet_gt_full_nolayers lite0_imagenet_gt_full_ideal"}
for arm in $ARMS; do
  # the arm's prepared cache first, on both cores (a no-op when it is complete)
  "$PY" -m app prepare --config "configs/train/ablation/rgbd_$arm.yaml" --workers 2
  "$PY" -m app train --config "configs/train/ablation/rgbd_$arm.yaml" --resume
done
for arm in $ARMS; do
  "$PY" -m app evaluate --store "runs/ablation/rgbd_$arm/store" --stereo classical \
    --dataset synth-val --dataset synth-test --dataset motorcycle --n 24 \
    --json "runs/ablation/rgbd_$arm/evaluation.json" --modes prop,rgbd
done
