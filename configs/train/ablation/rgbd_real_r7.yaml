# Real-data arm, not shipped: RGBD-SHG-SIDENet 0.4.0 (configs/train/rgbd_real.yaml) fine-tuned on the same
# real train split of
# ../shared/realstereo (configs/splits/realstereo.json), prepared again with SGBM matching the band right of
# the tele FOV as well (SgbmConfig.match_right_band, on by default since this version): the sparse channel
# and the prior now hold SGBM's matches there, which the 0.4.0 network never saw. Everything else as 0.4.0:
# sparse samples of SGBM, the classical completion as the prior, never the ground truth; the loss over
# labelled pixels in full-size pixels; half the images grey. No mirroring or jitter: they cost the rooms
# (configs/train/ablation/rgbd_real_aug.yaml). The 0.4.0 start is a candidate (step 0); the checkpoint is
# chosen on the real val split by the mean over KITTI and Middlebury of the pipeline's decision.
# The cache was prepared before the completion's planes were restricted to the tele FOV's pixels (later the
# same day; app/fusion/surround.py background_planes): its prior fits them to the band's matches as well.
# Measured on the real val split (the decision; KITTI / Middlebury / mean), 18 December, one thread:
#   step 0 (0.4.0 fed the band):  KITTI 31.41 %, Middlebury 52.18 %, mean 41.79 %  (the prior alone: 42.15 %)
#   step 100 / 200 / 300:         KITTI 30.61 / 30.21 / 30.28 %, Middlebury 55.54 / 53.97 / 56.03 %
#   step 400 / 500:               KITTI 29.90 / 30.51 %, Middlebury 56.35 / 55.49 %; means 42.09-43.15 %
# No checkpoint beat the start: 0.4.0 reads the band's matches through its sparse and prior channels as it
# is, and training on them buys the streets 1-1.5 points and costs the rooms 2-4, as every real fine-tune
# before. 0.4.0 stays shipped. This cache (data/prepared_real_r7) is the one configs/train/shg_real_r7.yaml
# trains on.
# Prepare (both cores, resumable):  python -m app prepare --config configs/train/ablation/rgbd_real_r7.yaml --workers 2
# Train / resume:                   python -m app train --config configs/train/ablation/rgbd_real_r7.yaml --resume
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.4.0
version: 0.0.4
run_dir: runs/rgbd_real_r7
store: runs/ablation_store
seed: 0
steps: 500
batch_size: 4
lr: 0.0002
warmup_steps: 25
val_every: 100
threads: 1
work_width: 384
sparse_source: sgbm
validate_as: decision
surround_sample_prob: 0.0
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r7, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 2}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
