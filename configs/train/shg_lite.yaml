# SHG-Fusion, lite profile, for both stereo sources: each step draws stereo=learned (the frozen trained
# MT-TW-SMNet's stereo map; RGBD-SHG-SIDENet samples its centre and gets the classical completion of it as
# its prior, as the pipeline does) or stereo=classical (SGBM's classical completion, as
# shg_classical_lite.yaml), so one shipped model serves the full mode with either source.
# Residual over the RGBD output, as the classical-only 0.1.0 (the direct form started far behind its input).
# 0.3.0: on samples rendered at full size and resized to the working width, as the service feeds it
# (data.render: full), over RGBD-SHG-SIDENet 0.3.0. 0.2.0 was trained on native 160x384 renders (runs/shg_lite/).
# Needs mt-tw-smnet and rgbd-shg-sidenet in model_store/ first.
# Resume:  python -m app train --config configs/train/shg_lite.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
version: 0.3.0
run_dir: runs/shg_lite_full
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
data: {cache_dir: data/prepared_full, families: [street, indoor, layers], hw: [128, 384], n_train: 2000, n_val: 48, render: full}
loss: {kind: huber_d1, d1_weight: 1.0}
