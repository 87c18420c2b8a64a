# Real-data arm, not shipped: configs/train/rgbd_real.yaml started from the shipped synthetic 0.3.0 instead of
# ImageNet (init_from), lr 2e-4, Middlebury repeated 4 times. Stopped at step 250 of 1500 for CPU. At step 0
# (0.3.0 as it is, fed today's prior) its decision D1 on the real val split was KITTI 55.3 %, Middlebury
# 64.7 % (the prior: 43.5 % mean); at step 250 KITTI 31.2 %, Middlebury 66.6 %: the synthetic start is far
# worse than the prior on real rooms and fine-tuning on the streets did not repair that (docs/models.md).
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init: imagenet
init_from: model_store/rgbd-shg-sidenet/0.3.0
version: 0.0.1
run_dir: runs/ablation/rgbd_real_finetune
store: runs/ablation/rgbd_real_finetune/store
seed: 0
steps: 1500
batch_size: 4
lr: 0.0002
warmup_steps: 50
val_every: 250
threads: 1
work_width: 384
sparse_source: sgbm
validate_as: decision
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r6, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 4}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
