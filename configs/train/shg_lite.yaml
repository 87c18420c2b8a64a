# SHG-Fusion, lite profile, trained on the outputs of the trained (frozen) MT-TW-SMNet and
# RGBD-SHG-SIDENet from model_store/. Resume:  python -m app train --config configs/train/shg_lite.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
version: 0.1.0
run_dir: runs/shg_lite
store: model_store
seed: 0
steps: 3000
batch_size: 4
lr: 0.001
warmup_steps: 100
val_every: 250
threads: 1
work_width: 384
upstream: {mt-tw-smnet: mt-tw-smnet, rgbd-shg-sidenet: rgbd-shg-sidenet}
data: {cache_dir: data/prepared, families: [street, indoor, layers], hw: [160, 384], n_train: 2000, n_val: 48}
loss: {kind: huber_d1, d1_weight: 1.0}
