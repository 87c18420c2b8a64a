# RGBD-SHG-SIDENet on all three kinds of real pair, with the scale anchor (issue 22, 21 December, evening).
# The shipped 0.7.0 saw KITTI's streets only (Middlebury repeated 0 times), and auto keeps it off every scene
# below its training scale: on rooms and ETH3D it lost to prop at every scale. This run fine-tunes it on
# the real train split's KITTI frames, rooms and ETH3D pairs with balanced repeats (124 streets; the rooms
# and the ETH3D pairs listed 4 and 8 times per epoch), with its disparity inputs divided by the scene's
# measured scale (SGBM's median in the tele FOV) times 6 working px, KITTI's median, and its output brought
# back (scale_reference_px): a 2-px ETH3D scene and a 100-px room are the same problem to it, and KITTI's
# frames look to it as they did. Mirrored crops and brightness/gamma jitter, half the images grey. The loss
# covers every labelled pixel of the image, the FOV's too. The checkpoint is chosen on the val split by the
# mean over kinds of the pipeline's decision D1 (rgbd_ds); the cross-validated modes search then scores it
# only on scenes it did not train on, which include those val scenes (so its figure is a little optimistic).
# KITTI and ETH3D are non-commercial: so are these weights.
# Train / resume (both cores, ~1.4 s a step):
#   python -m app train --config configs/train/ablation/rgbd_allkinds_r13.yaml --resume --max-minutes 55
name: rgbd-shg-sidenet
architecture: rgbd-shg-sidenet
profile: lite-lite0
overrides: {sparse_channel: true, validity_channel: true, prior_channel: true, residual: true}
init_from: model_store/rgbd-shg-sidenet/0.7.0
version: 0.0.13
run_dir: runs/rgbd_allkinds_r13
store: runs/ablation_store
seed: 0
steps: 2400
batch_size: 4
lr: 0.0002
warmup_steps: 50
val_every: 300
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
