# MT-TW-SMNet, lite profile: the paper's multitask stereo + single-image network, L = L_SM + 1.0 * L_SIDE.
# 2000 steps (started as 3000, shortened at step 250 on resume to fit the sitting; the cosine schedule then
# continued from its value at 250/2000). About 1.6 s per step on one idle CPU thread at batch 4, 160x384.
# Resume:  python -m app train --config configs/train/mt_lite.yaml --resume
name: mt-tw-smnet
architecture: mt-tw-smnet
profile: lite
version: 0.1.0
run_dir: runs/mt_lite
store: model_store
seed: 0
steps: 2000
batch_size: 4
lr: 0.001
warmup_steps: 100
val_every: 250
threads: 1
work_width: 384
data: {cache_dir: data/prepared, families: [street, indoor, layers], hw: [160, 384], n_train: 2000, n_val: 48}
loss: {kind: huber, side_weight: 1.0}
