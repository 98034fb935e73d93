# sfmlearner demo, the pose model: from the depth model's DispNet, a car's arc at one speed, a cost volume reaching +-16 pixels, frames unscaled, without automasking (docs/EXPERIMENTS.md).
# 5-frame snippets (the pose is scored on them) at the depth model's size; data.root, train.out_dir, eval.* and,
# with init_networks: depth, init_checkpoint (the depth run's last) are set by the demo.
data:
  seq_length: 5
  height: 64
  width: 208
  num_workers: 0
  prefetch: 2
  random_scale_crop: false
model:
  width_mult: 0.25
  disp_init: 2.5
  explainability: false
  pose_motion: vehicle_constant_speed
  pose_input: cost_volume
  cost_radius: 8
loss:
  ssim_weight: 0.85
  automask: false
  smoothness: edge_aware
  smooth_weight: 0.001
  validity_mask: true
optim:
  batch_size: 4
  lr: 2.0e-3
  schedule: cosine
  ema_decay: 0.99
train:
  steps: 2500
  init_networks: depth
  seed: 0
  device: auto
  log_every: 50
  image_every: 500
  val_every: 500
  checkpoint_every: 500
  keep_last: 2
