# RGBD-SHG-SIDENet 0.4.0: the shipped 0.3.0 (synthetic full-size renders, ImageNet Lite0 encoder) fine-tuned
# on the real train split of ../shared/realstereo (configs/splits/realstereo.json): 124 KITTI 2012 street
# frames, 8 Middlebury room pairs (repeated 4 times per epoch) and 4 synthetic frames. Each pair is prepared
# as the service sees it: SGBM and the classical completion at full size with today's (real-tuned)
# defaults, then resized to the 384-px working width; the sparse channel samples SGBM's centre and the
# prior is that completion, never the ground truth. The loss runs over labelled pixels only (KITTI's LiDAR
# is sparse). Half the training images are turned grey: KITTI 2012 is grey, users send colour.
# The checkpoint is chosen on the real val split: the mean of KITTI's and Middlebury's D1 in full-size pixels.
# KITTI is CC BY-NC-SA 3.0: these weights are for non-commercial use (MODEL_CARD.md).
# Prepare (both cores, resumable):  python -m app prepare --config configs/train/rgbd_real.yaml --workers 2
# Train / resume:                   python -m app train --config configs/train/rgbd_real.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init: imagenet
init_from: model_store/rgbd-shg-sidenet/0.3.0
version: 0.4.0
run_dir: runs/rgbd_real
store: model_store
seed: 0
steps: 3000
batch_size: 4
lr: 0.0005
warmup_steps: 50
val_every: 250
threads: 1
work_width: 384
sparse_source: sgbm
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 4}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0}
