# SHG-Fusion, lite profile, for both stereo sources: each step draws stereo=learned (the frozen trained
# MT-TW-SMNet's stereo map; RGBD-SHG-SIDENet samples its centre and gets the classical completion of it as
# its prior, as the pipeline does) or stereo=classical (SGBM's classical completion, as
# shg_classical_lite.yaml), so one shipped model serves the full mode with either source.
# Residual over the RGBD output, as the classical-only 0.1.0 (the direct form started far behind its input).
# Needs mt-tw-smnet and rgbd-shg-sidenet in model_store/ first.
# Resume:  python -m app train --config configs/train/shg_lite.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
version: 0.2.0
run_dir: runs/shg_lite
store: model_store
seed: 0
steps: 800
batch_size: 4
lr: 0.001
warmup_steps: 50
val_every: 100
threads: 1
work_width: 384
upstream: {mt-tw-smnet: mt-tw-smnet, rgbd-shg-sidenet: rgbd-shg-sidenet}
stereo_source: mixed
data: {cache_dir: data/prepared, families: [street, indoor, layers], hw: [160, 384], n_train: 2000, n_val: 48}
loss: {kind: huber_d1, d1_weight: 1.0}
