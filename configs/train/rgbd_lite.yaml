# RGBD-SHG-SIDENet, lite profile, as a correction of the classical completion (issue: the surround).
# Inputs: wide RGB + 20 % sparse ground-truth samples in the tele FOV (+ validity) + the classical
# completion of SGBM's centre as a prior channel; it predicts a residual over that prior.
# Resume exactly after an interruption:  python -m app train --config configs/train/rgbd_lite.yaml --resume
# (The first run was started with steps: 6000 and shortened to 3200 at step 2250, on resume, to fit the
# session: the cosine schedule then continued from its value at 2250/3200.)
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
version: 0.1.0
run_dir: runs/rgbd_lite
store: model_store
seed: 0
steps: 3200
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
