# Surround ablation arm: lite0_imagenet_gt_full on scenes rendered with ideal sensors (no exposure, white-balance,
# blur or noise randomisation; same scenes, textures and lighting). One change against lite0_imagenet_gt_full.
# Run all:  bash scripts/ablation.sh    (each arm exports into its run folder's store/, never model_store/)
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init: imagenet
version: 0.0.1
run_dir: runs/ablation/rgbd_lite0_imagenet_gt_full_ideal
store: runs/ablation/rgbd_lite0_imagenet_gt_full_ideal/store
seed: 0
steps: 1250
batch_size: 4
lr: 0.001
warmup_steps: 100
val_every: 250
threads: 1
work_width: 384
sparse_source: gt
surround_sample_prob: 0.0
data: {cache_dir: data/prepared_full_ideal, families: [street, indoor, layers], hw: [128, 384], n_train: 2000, n_val: 48, render: full, camera_effects: false}
loss: {kind: huber_d1, d1_weight: 1.0}
