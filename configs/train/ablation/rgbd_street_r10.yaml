# Street arm, round 10: RGBD-SHG-SIDENet 0.5.0 fine-tuned for street scenes only: the KITTI frames of the real
# train split prepared as today's classical path prepares them (data/prepared_real_r10: the completion with a
# street's sides and upright objects; the cache of configs/train/ablation/rgbd_real_r10.yaml), the rooms left
# out (kind_repeat 0). The default mode `auto` answers a street with `full` and every other scene with `prop`,
# so this model only has to be good on streets: the checkpoint is chosen on the real val split's KITTI frames
# (select_on: kitti, the pipeline's decision). The 0.5.0 start is a candidate (step 0).
# Measured on the real val split's KITTI frames (the decision D1), 18 December, two threads (12 min to step 500,
# beside evaluation jobs part of the time):
#   step 0 (0.5.0 on these inputs): 33.49 %
#   step 75 / 150 / 225:            29.26 / 28.34 / 28.67 %
#   step 300 / 375 / 450:           28.55 / 28.79 / 29.15 %
# Stopped at step 500 of 600 (rising since step 150). The step-150 export is RGBD-SHG-SIDENet 0.6.0
# (python -m app promote runs/ablation_store/rgbd-shg-sidenet/0.0.9 --version 0.6.0). On the rooms, which it
# never saw and `auto` does not send it, it scores 66.0 % (the decision).
# KITTI is CC BY-NC-SA 3.0: these weights are for non-commercial use.
# Train / resume:  python -m app train --config configs/train/ablation/rgbd_street_r10.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.5.0
version: 0.0.9
run_dir: runs/rgbd_street_r10
store: runs/ablation_store
seed: 0
steps: 600
batch_size: 4
lr: 0.0003
warmup_steps: 25
val_every: 75
threads: 2
work_width: 384
sparse_source: sgbm
validate_as: decision
select_on: kitti
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r10, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 0}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
