# Real-data arm, round 10: RGBD-SHG-SIDENet 0.5.0 fine-tuned on the round-10 inputs (data/prepared_real_r10:
# the completion with a street's sides and upright objects, the tele FOV's holes closed by the farther row
# neighbour), at a lower rate than training from the start (configs/train/ablation/rgbd_real_r10.yaml), whose
# network never beat its own prior. The 0.5.0 start is a candidate (step 0). Checkpoints chosen on the real
# val split by the mean over KITTI and Middlebury of the pipeline's decision.
# Measured on the real val split (the decision; KITTI / Middlebury / mean), 18 December, one thread:
#   step 0 (0.5.0 on these inputs): 33.49 / 47.73 / 40.61 %
#   step 100 / 200:                 29.00 / 52.07 / 40.53 %, 29.37 / 54.58 / 41.97 %
# Stopped at step 200 of 500: the streets gained 4 points and the rooms lost 4 to 7, as in every earlier
# fine-tune. Through the pipeline the step-100 export measured rgbd_ds 28.95 / 51.64 % and full (with
# SHG-Fusion 0.5.0) 28.89 / 52.10 %, against prop's 29.85 / 45.70 %: better on streets, much worse on rooms.
# That split is what the default mode `auto` and the streets-only arm (rgbd_street_r10.yaml) act on.
# KITTI is CC BY-NC-SA 3.0: these weights are for non-commercial use.
# Train / resume:  python -m app train --config configs/train/ablation/rgbd_real_r10_finetune.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.5.0
version: 0.0.8
run_dir: runs/rgbd_real_r10_finetune
store: runs/ablation_store
seed: 0
steps: 500
batch_size: 4
lr: 0.0003
warmup_steps: 25
val_every: 100
threads: 1
work_width: 384
sparse_source: sgbm
validate_as: decision
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r10, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 2}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
