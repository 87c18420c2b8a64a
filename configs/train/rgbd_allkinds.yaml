# RGBD-SHG-SIDENet trained on all kinds, anchored (rgbd-shg-sidenet-allkinds 0.1.0): the all-kinds recipe
# of configs/train/cv/rgbd_allkinds_cv.yaml (cross-validated over the real folder's folds:
# docs/cross_validation.md), fitted on the committed train split (124 KITTI
# frames, 25 rooms x4, 13 ETH3D pairs x8 per epoch) from the shipped 0.7.0, with the scale anchor. Its
# export is the last step's (600; export: last): the val split's scenes choose nothing, so the modes search
# scores it on them without bias. KITTI and ETH3D are non-commercial: so are these weights.
#   python -m app train --config configs/train/rgbd_allkinds.yaml --resume
name: rgbd-shg-sidenet-allkinds
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.7.0
version: 0.1.0
run_dir: runs/rgbd_allkinds_0.1.0
store: runs/ablation_store
seed: 0
steps: 600
batch_size: 4
lr: 0.0002
warmup_steps: 50
val_every: 100
export: last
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
