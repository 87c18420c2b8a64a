# SHG-Fusion, round 11: 0.6.0 on top of the frozen RGBD-SHG-SIDENet of configs/train/ablation/rgbd_street_r11.yaml
# (its export in runs/ablation_store), both fed the round-9 classical completion (data/prepared_real_r11: the
# street sides continued into the strip of the tele FOV that the tele does not see, each row's continuation
# voted on by its neighbours). KITTI train frames only, chosen on the real val split's KITTI frames, as
# `auto` runs `full` on streets only. Step 0, 0.6.0's weights on these inputs, is a candidate.
# Measured on the real val split's KITTI frames (the decision D1, the trainer's measurement), 18 December, two
# threads, 2 min for 150 steps:
#   step 0 (0.6.0 on these inputs): 27.96 %
#   step 50 / 100 / 150:            28.06 / 27.96 / 28.02 %
# The trainer chose step 100 (a tie with step 0 at the printed digits): SHG-Fusion 0.7.0 (python -m app promote
# runs/ablation_store/shg-fusion/0.0.12 --version 0.7.0).
# KITTI is CC BY-NC-SA 3.0: these weights are for non-commercial use.
# Train / resume:  python -m app train --config configs/train/shg_street_r11.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
init_from: model_store/shg-fusion/0.6.0
version: 0.0.12
run_dir: runs/shg_street_r11
store: runs/ablation_store
seed: 0
steps: 150
batch_size: 4
lr: 0.0002
warmup_steps: 25
val_every: 50
threads: 2
work_width: 384
upstream: {rgbd-shg-sidenet: rgbd-shg-sidenet}
stereo_source: classical
validate_as: decision
select_on: kitti
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r11, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 0}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
