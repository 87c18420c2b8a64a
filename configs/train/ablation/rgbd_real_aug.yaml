# Real-data arm, not shipped: the shipped RGBD-SHG-SIDENet 0.4.0 (configs/train/rgbd_real.yaml) fine-tuned
# further on the same real train split with mirrored crops and a brightness/gamma jitter (DataConfig.flip_prob,
# jitter), at a third of 0.4.0's peak learning rate. 0.4.0's own validation D1 had turned up after step 500
# while its training loss kept falling, so the question was whether augmentation lets it learn more.
# Measured on the real val split (the pipeline's decision; KITTI / Middlebury / their mean, the selection
# objective), 17 December, one thread, the machine shared:
#   step 0 (0.4.0 as shipped):         KITTI 32.65 %, Middlebury 53.31 %, mean 42.98 %
#   this config, step 125 / 250:       KITTI 30.59 / 30.34 %, Middlebury 57.75 / 60.57 %, mean 44.17 / 45.46 %
#   Middlebury 6x per epoch, 1000 steps (kind_repeat {middlebury: 6}), step 125 / 250:
#                                      KITTI 31.77 / 33.42 %, Middlebury 61.11 / 64.96 %, mean 46.44 / 49.19 %
# The streets gain 2.3 points; the four validation rooms lose 4 to 12, and lose more the more often the 8
# training rooms are shown: the network learns those rooms, not rooms. Both runs were stopped at step 250
# or soon after; 0.4.0 stays shipped (docs/models.md, "Real photographs").
# Train / resume:  python -m app train --config configs/train/ablation/rgbd_real_aug.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.4.0
version: 0.0.2
run_dir: runs/rgbd_real_aug_repeat2
store: model_store
seed: 0
steps: 1500
batch_size: 4
lr: 0.0003
warmup_steps: 50
val_every: 125
threads: 1
work_width: 384
sparse_source: sgbm
validate_as: decision
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r6, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 2}, gray_prob: 0.5,
       flip_prob: 0.5, jitter: 0.2}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
