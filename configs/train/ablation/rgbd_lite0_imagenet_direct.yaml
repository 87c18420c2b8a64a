# Surround ablation arm: the paper's direct form -- no prior channel, no residual: the network predicts the disparity itself.
# Every arm: same data, seed, schedule (1250 steps, cosine) and loss; one change against lite0_imagenet_gt (the shipped recipe).
# Run all:  bash scripts/ablation.sh    (each arm exports into its run folder's store/, never model_store/)
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: false, residual: false, num_bins: 48}
init: imagenet
version: 0.0.1
run_dir: runs/ablation/rgbd_lite0_imagenet_direct
store: runs/ablation/rgbd_lite0_imagenet_direct/store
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
data: {cache_dir: data/prepared, families: [street, indoor, layers], hw: [160, 384], n_train: 2000, n_val: 48}
loss: {kind: huber_d1, d1_weight: 1.0}
