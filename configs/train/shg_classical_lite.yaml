# SHG-Fusion, lite profile, trained for the classical stereo source: it fuses the (frozen) trained
# RGBD-SHG-SIDENet's output with the classical completion of SGBM, exactly as the pipeline's
# shg/full modes do with stereo=classical. Needs rgbd-shg-sidenet in model_store/ first.
# It predicts a residual over the RGBD output (disp_a): the paper's direct form (residual: false) reached
# only 53.6 % validation D1 after 200 steps here, against 48.0 % for the completion and 32.5 % for the
# RGBD model it fuses, so it started from far behind its own input.
# Resume:  python -m app train --config configs/train/shg_classical_lite.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
version: 0.1.0
run_dir: runs/shg_classical_lite
store: model_store
seed: 0
steps: 800
batch_size: 4
lr: 0.001
warmup_steps: 50
val_every: 100
threads: 1
work_width: 384
upstream: {rgbd-shg-sidenet: rgbd-shg-sidenet}
stereo_source: classical
data: {cache_dir: data/prepared, families: [street, indoor, layers], hw: [160, 384], n_train: 2000, n_val: 48}
loss: {kind: huber_d1, d1_weight: 1.0}
