# The main job's training (sfmlearner demo): a narrow network (width 0.25) at
# the paper's resolution, 5-frame snippets so one model serves both the depth
# and the pose evaluation, the paper's loss plus validity masking of
# out-of-image samples. Without it, the sources ahead of the target (the
# camera moves forward) send border pixels outside the image, zero padding
# makes forward motion look costly there, and the pose net learned the
# motion to past frames only (measured: +0.025/+0.013 vs -0.001/-0.000 in z).
# data.root and train.out_dir are set by the demo. About 0.33 s a step here.
data:
  seq_length: 5
  height: 128
  width: 416
  num_workers: 1
  prefetch: 2
  random_scale_crop: true
model:
  width: 0.25
  explainability: true
loss:
  smooth_weight: 0.5
  exp_weight: 0.2
  validity_mask: true
optim:
  batch_size: 4
  lr: 5.0e-4
train:
  steps: 1200
  seed: 0
  device: auto
  log_every: 50
  image_every: 400
  val_every: 400
  checkpoint_every: 400
  keep_last: 2
