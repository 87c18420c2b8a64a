# Cross-validation of the all-kinds recipe for RGBD-SHG-SIDENet (issue 22): round 13's fine-tune
# (configs/train/ablation/rgbd_allkinds_r13.yaml: the shipped 0.7.0 on KITTI, rooms and ETH3D with balanced
# repeats and the scale anchor) trained once per fold of the real folder, on every scene outside the fold,
# and validated on the fold (the pipeline's decision, D1 per kind), so its step count is chosen on scenes it
# did not train on. Round 13 chose step 300 on the val split it was then scored on; here every fold's run
# validates every 100 steps from step 0 (0.7.0 itself) to 600. KITTI's held-out frames are the val split's only:
# 0.7.0 trained on the rest, which therefore train in every fold. The folds borrow the prepared samples of
# round 13's cache (the completion's settings of that day, recorded in it).
#   python -m app train --config configs/train/cv/rgbd_allkinds_cv.yaml --cv-fold 0 --resume   # 0..4
#   python -m app train --config configs/train/cv/rgbd_allkinds_cv.yaml --cv-report
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.7.0
version: 0.0.14
run_dir: runs/cv_rgbd_allkinds
store: runs/ablation_store
seed: 0
steps: 600
batch_size: 4
lr: 0.0002
warmup_steps: 50
val_every: 100
threads: 2
work_width: 384
sparse_source: sgbm
validate_as: decision
select_on: mean
scale_reference_px: 6.0
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r13, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 4, eth3d: 8}, gray_prob: 0.5, flip_prob: 0.5, jitter: 0.2}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
