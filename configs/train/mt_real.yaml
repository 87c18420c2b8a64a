# MT-TW-SMNet 0.2.0: the shipped lite 0.1.0 (synthetic scenes, from scratch) fine-tuned on the real train
# split of ../shared/realstereo (configs/splits/realstereo.json), L_SM + 1.0 L_SIDE over labelled pixels
# only, half the images grey, the checkpoint chosen on the real val split (mean of KITTI's and Middlebury's
# D1 of the stereo branch, in full-size pixels). The issue's question is whether a real fine-tune lets the
# learned stereo source beat SGBM in the tele FOV; the README and docs/models.md give the answer.
# KITTI is CC BY-NC-SA 3.0: these weights are for non-commercial use.
# Train / resume:  python -m app train --config configs/train/mt_real.yaml --resume
name: mt-tw-smnet
architecture: mt-tw-smnet
profile: lite
init_from: model_store/mt-tw-smnet/0.1.0
version: 0.2.0
run_dir: runs/mt_real
store: model_store
seed: 0
steps: 1500
batch_size: 4
lr: 0.0005
warmup_steps: 50
val_every: 250
threads: 1
work_width: 384
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 4}, gray_prob: 0.5}
loss: {kind: huber, side_weight: 1.0}
