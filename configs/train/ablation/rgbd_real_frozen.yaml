# Real-data arm, not shipped: configs/train/ablation/rgbd_real_aug.yaml with one change, the ImageNet
# EfficientNet-Lite0 encoder frozen at 0.4.0's weights (``freeze: [features.encoder]``, 0.70 M of the 1.21 M
# parameters, BatchNorm statistics included). The aug arm gained on the streets and lost on the rooms, more
# the more it trained: the question is whether the loss on the rooms lives in the encoder, which fine-tuning
# on 124 street frames and 8 room pairs specialises (the reason LP-FT and WiSE-FT keep a pretrained encoder).
# Measured on the real val split (the pipeline's decision, SGBM's holes closed by row; KITTI / Middlebury /
# mean), 18 December, one thread beside an evaluation:
#   step 0 (0.4.0 as shipped):    KITTI 32.56 %, Middlebury 53.52 %, mean 43.04 %
#   step 125 / 250 / 375:         KITTI 30.71 / 30.58 / 30.07 %, Middlebury 55.62 / 58.37 / 66.71 %,
#                                 mean 43.17 / 44.47 / 48.39 %
# No: the rooms are lost as fast as with the encoder trained (the aug arm: 57.75 / 60.57 % at 125 / 250),
# so what specialises is the decoder's residual, not the encoder. Stopped at step 400; 0.4.0 stays shipped.
# Train / resume:  python -m app train --config configs/train/ablation/rgbd_real_frozen.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.4.0
version: 0.0.3
run_dir: runs/rgbd_real_frozen
store: runs/ablation_store
seed: 0
steps: 1000
batch_size: 4
lr: 0.0003
warmup_steps: 50
val_every: 125
threads: 1
work_width: 384
sparse_source: sgbm
validate_as: decision
surround_sample_prob: 0.0
freeze: [features.encoder]
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r6, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 2}, gray_prob: 0.5,
       flip_prob: 0.5, jitter: 0.2}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
