# Street arm, round 11: RGBD-SHG-SIDENet 0.6.0 fed the round-9 classical completion (docs/tuning.md: the
# street sides continued into the strip of the tele FOV the tele does not see, and each row's continuation
# voted on by its neighbours; cache data/prepared_real_r11), fine-tuned on the KITTI frames of the real train
# split (the rooms left out: `auto` answers rooms with `prop`) and chosen on the real val split's KITTI frames
# (select_on: kitti, the pipeline's decision). Step 0, 0.6.0's weights on these inputs, is a candidate.
# Measured on the real val split's KITTI frames (the decision D1, the trainer's measurement), 18 December, two
# threads, 4 min for 300 steps:
#   step 0 (0.6.0 on these inputs): 28.05 %
#   step 50 / 100 / 150:            28.28 / 28.39 / 28.29 %
#   step 200 / 250 / 300:           28.43 / 28.65 / 28.52 %
# No step beat the start. The step-0 export (0.6.0's weights, the same sha256, with the round-9 completion
# recorded as its prior) is RGBD-SHG-SIDENet 0.7.0 (python -m app promote
# runs/ablation_store/rgbd-shg-sidenet/0.0.11 --version 0.7.0).
# KITTI is CC BY-NC-SA 3.0: these weights are for non-commercial use.
# Prepare:        python -m app prepare --config configs/train/ablation/rgbd_street_r11.yaml --workers 2
# Train / resume: python -m app train --config configs/train/ablation/rgbd_street_r11.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.6.0
version: 0.0.11
run_dir: runs/rgbd_street_r11
store: runs/ablation_store
seed: 0
steps: 300
batch_size: 4
lr: 0.0002
warmup_steps: 25
val_every: 50
threads: 2
work_width: 384
sparse_source: sgbm
validate_as: decision
select_on: kitti
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r11, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 0}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
