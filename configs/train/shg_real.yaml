# SHG-Fusion 0.4.0: the shipped 0.3.0 fine-tuned on the real train split of ../shared/realstereo on top of
# the frozen real-data RGBD-SHG-SIDENet (0.4.0, configs/train/rgbd_real.yaml; train that first). It fuses
# the RGBD output with the classical completion of SGBM, exactly as `full` does with stereo=classical (the
# default source). Only the classical path is trained: the learned stereo source loses to SGBM on real
# data (docs/models.md), and a mixed run would recompute the completion of MT-TW-SMNet's centre per sample.
# The checkpoint is chosen on the real val split (the decision, as `full` answers); the 0.3.0 start is a
# candidate too (step 0). Loss in full-size pixels. KITTI is CC BY-NC-SA 3.0: non-commercial use only.
# Train / resume:  python -m app train --config configs/train/shg_real.yaml --resume
name: shg-fusion
architecture: shg-fusion
profile: lite
overrides: {residual: true, residual_range: 16.0}
init_from: model_store/shg-fusion/0.3.0
version: 0.4.0
run_dir: runs/shg_real
store: model_store
seed: 0
steps: 400
batch_size: 4
lr: 0.0005
warmup_steps: 50
val_every: 100
threads: 1
work_width: 384
upstream: {rgbd-shg-sidenet: rgbd-shg-sidenet}
stereo_source: classical
validate_as: decision
data: {source: realstereo, root: ../shared/realstereo, cache_dir: data/prepared_real_r6, hw: [128, 384], render: full,
       kind_repeat: {middlebury: 2}, gray_prob: 0.5}
loss: {kind: huber_d1, d1_weight: 1.0, full_size_px: true}
