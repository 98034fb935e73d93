# The GPU recipe (scripts/gpu_train.sh): the paper's size, width, snippets and batch with the demo's loss.
# data.root, train.out_dir and eval.* are set by the demo; train.max_seconds by the script.
data:
  seq_length: 3
  height: 128
  width: 416
  num_workers: 4
  prefetch: 4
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
  steps: 200000
  seed: 0
  device: auto
  log_every: 50
  image_every: 1000
  val_every: 0
  checkpoint_every: 1000
  keep_last: 2
