# A tiny network at 64 x 208 for tests and quick checks on a CPU.
data:
  root: data/kitti_3
  seq_length: 3
  height: 64
  width: 208
  num_workers: 1
  prefetch: 2
  random_scale_crop: true
model:
  width_mult: 0.25
  explainability: true
loss:
  smooth_weight: 0.5
  exp_weight: 0.2
optim:
  batch_size: 4
  lr: 5.0e-4
train:
  steps: 300
  seed: 0
  device: cpu
  out_dir: runs/tiny
  log_every: 25
  image_every: 100
  val_every: 100
  checkpoint_every: 100
  keep_last: 2
