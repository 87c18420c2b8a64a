# SHG-Fusion 0.5.0: 0.4.0 (configs/train/shg_real.yaml) fine-tuned on the real train split of
# ../shared/realstereo as today's classical path prepares it (data/prepared_real_r8: SGBM with the band
# right of the tele FOV, the completion's planes fitted to the FOV's matches; the cache of
# configs/train/ablation/rgbd_real_r8.yaml), on top of the frozen RGBD-SHG-SIDENet 0.5.0 (that arm,
# promoted). It fuses the RGBD output with the classical completion of SGBM, as `full` does with
# stereo=classical. The 0.4.0 start is a candidate (step 0); the checkpoint is chosen on the real val split by
# the mean over KITTI and Middlebury of the pipeline's decision. KITTI is CC BY-NC-SA 3.0: non-commercial use.
# Measured on the real val split (the decision; KITTI / Middlebury / mean), 18 December, one thread, 7 min:
#   step 0 (0.4.0 on RGBD 0.5.0): KITTI 32.84 %, Middlebury 48.23 %, mean 40.53 %
#   step 100 (exported, 0.5.0):   KITTI 31.49 %, Middlebury 48.20 %, mean 39.84 %
#   step 200 / 300 / 400:         mean 39.94 / 40.00 / 39.86 %
# Train / resume:  python -m app train --config configs/train/shg_real_r8.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
init_from: model_store/shg-fusion/0.4.0
version: 0.5.0
run_dir: runs/shg_real_r8
store: model_store
seed: 0
steps: 400
batch_size: 4
lr: 0.0003
warmup_steps: 25
val_every: 100
threads: 1
work_width: 384
upstream: {rgbd-shg-sidenet: rgbd-shg-sidenet}
stereo_source: classical
validate_as: decision
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r8, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 2}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
