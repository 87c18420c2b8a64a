# Real-data arm, not shipped: SHG-Fusion 0.4.0 (configs/train/shg_real.yaml) fine-tuned on the real train split of
# ../shared/realstereo prepared with SGBM's band right of the tele FOV (data/prepared_real_r7, the cache of
# configs/train/ablation/rgbd_real_r7.yaml), on top of the frozen RGBD-SHG-SIDENet the store serves. Fuses the RGBD
# output with the classical completion of SGBM, as `full` does with stereo=classical. The 0.4.0 start is a
# candidate (step 0); the checkpoint is chosen on the real val split by the mean over KITTI and Middlebury of
# the pipeline's decision. KITTI is CC BY-NC-SA 3.0: non-commercial use only.
# The cache was prepared before the completion's planes were restricted to the tele FOV's pixels (later the
# same day; app/fusion/surround.py background_planes): its prior fits them to the band's matches as well.
# Measured on the real val split (the decision; KITTI / Middlebury / mean), 18 December, one thread, on
# RGBD-SHG-SIDENet 0.4.0:
#   step 0 (0.4.0 fed the band):  KITTI 30.89 %, Middlebury 52.12 %, mean 41.50 %
#   step 100 / 200 / 300:         KITTI 31.07 / 31.01 / 31.23 %, Middlebury 52.15 / 52.29 / 52.30 %,
#                                 mean 41.61 / 41.65 / 41.77 %
# No checkpoint beat the start; stopped after step 300. 0.4.0 stays shipped.
# Train / resume:  python -m app train --config configs/train/ablation/shg_real_r7.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
init_from: model_store/shg-fusion/0.4.0
version: 0.0.5
run_dir: runs/shg_real_r7
store: model_store   # its upstream RGBD comes from the store; 0.0.5 stays below the served 0.4.0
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
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r7, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 2}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
