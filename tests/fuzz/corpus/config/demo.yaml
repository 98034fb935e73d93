# The main job's training (sfmlearner demo): a narrow network (width 0.25) at
# a reduced size (64 x 208) so that 2000 steps fit the demo's budget on two
# cores (about 4.5 steps/s here), 5-frame snippets so one model serves both
# the depth and the pose evaluation.
#
# What made the networks learn structure on the synthetic world (measured on
# its held-out drive, see the README): the paper's loss (L1, second-order
# smoothness 0.5 on disparity, explainability 0.2) flattened the disparity
# to a constant within a few hundred steps (abs_rel 0.42-0.50, everything but
# the sky at one depth); monodepth2's photometric error (0.85 SSIM + 0.15 L1
# on [0,1]) with its automasking and an edge-aware smoothness on the
# mean-normalised disparity at 1e-3 lets depth form (abs_rel 0.306, a1 0.667
# after 2000 steps). The sum over sources (the paper's) is kept: the
# per-pixel minimum (monodepth2) gave similar depth but left the far sources'
# poses unconstrained. Validity masking zeroes samples outside the source
# image (without it the pose net learned the motion to past frames only).
# data.root and train.out_dir are set by the demo.
data:
  seq_length: 5
  height: 64
  width: 208
  num_workers: 1
  prefetch: 2
  random_scale_crop: true
model:
  width: 0.25
  explainability: false
loss:
  ssim_weight: 0.85
  automask: true
  smoothness: edge_aware
  smooth_weight: 0.001
  validity_mask: true
optim:
  batch_size: 4
  lr: 5.0e-4
train:
  steps: 2000
  seed: 0
  device: auto
  log_every: 50
  image_every: 500
  val_every: 500
  checkpoint_every: 500
  keep_last: 2
