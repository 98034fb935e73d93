# The real-data experiment (README, "A real-data example"): the full-width networks at 128 x 416 with the demo's loss on drive 0013's frames 0..99, the held-out curve on its Eigen test frames 100..140.
data:
  root: data/drive0013_3
  seq_length: 3
  height: 128
  width: 416
  num_workers: 0
  random_scale_crop: true
model:
  width_mult: 1.0
  disp_init: 2.5
  explainability: false
loss:
  ssim_weight: 0.85
  automask: true
  smoothness: edge_aware
  smooth_weight: 0.001
  validity_mask: true
optim:
  batch_size: 4
  lr: 2.0e-4
train:
  steps: 4000
  max_seconds: 3300
  seed: 0
  device: auto
  out_dir: runs/drive0013
  log_every: 50
  image_every: 250
  val_every: 0
  checkpoint_every: 250
  keep_last: 4
eval:
  every: 250
  kitti_dir: ../shared/data/kitti_raw
  test_files: data/drive0013_3/test13.txt
  train_files: data/drive0013_3/train13.txt
