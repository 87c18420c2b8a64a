# RGBD-SHG-SIDENet 0.5.0: 0.4.0 (configs/train/rgbd_real.yaml) fine-tuned further on the same real train
# split, with the augmentation 0.4.0 lacked. 0.4.0's validation D1 turned up after step 500 while its training
# loss kept falling: 136 pairs, each seen whole and unchanged once per epoch, are learnt by heart. Here half
# the crops are mirrored and every image gets a brightness and gamma jitter (DataConfig.flip_prob, jitter),
# at a third of 0.4.0's peak learning rate. 0.4.0 itself is scored first (step 0): it ships again unless a
# later checkpoint beats it on the real val split (the pipeline's decision, the mean of KITTI's and
# Middlebury's D1). Same cache as 0.4.0 (prepare with rgbd_real.yaml). KITTI is CC BY-NC-SA 3.0:
# non-commercial use only.
# Train / resume:  python -m app train --config configs/train/rgbd_real_aug.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.4.0
version: 0.5.0
run_dir: runs/rgbd_real_aug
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
