# SHG-Fusion 0.6.0: 0.5.0 (configs/train/shg_real_r8.yaml) fine-tuned for street scenes only, on top of the
# frozen RGBD-SHG-SIDENet 0.6.0 (configs/train/ablation/rgbd_street_r10.yaml, promoted): the KITTI frames of
# the real train split as today's classical path prepares them (data/prepared_real_r10: SGBM with the band
# right of the tele FOV, the completion with a street's sides and upright objects). It fuses the RGBD output
# with that completion, as `full` does with stereo=classical. The default mode `auto` runs `full` on streets
# only, so the checkpoint is chosen on the real val split's KITTI frames (select_on: kitti, the pipeline's
# decision); the 0.5.0 start is a candidate (step 0). KITTI is CC BY-NC-SA 3.0: non-commercial use.
# Train / resume:  python -m app train --config configs/train/shg_street_r10.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
init_from: model_store/shg-fusion/0.5.0
version: 0.6.0
run_dir: runs/shg_street_r10
store: model_store
seed: 0
steps: 300
batch_size: 4
lr: 0.0003
warmup_steps: 25
val_every: 75
threads: 2
work_width: 384
upstream: {rgbd-shg-sidenet: rgbd-shg-sidenet}
stereo_source: classical
validate_as: decision
select_on: kitti
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r10, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 0}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
