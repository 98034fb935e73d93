# sfmlearner demo, the depth model: 7-frame snippets, sized for two CPU cores, its PoseExpNet given the cost volume, frames unscaled (its runs: docs/EXPERIMENTS.md §26-28).
# data.root, train.out_dir and eval.* (the held-out drive and sequence, every 250 steps) are set by the demo.
data:
  seq_length: 7
  height: 64
  width: 208
  num_workers: 0
  prefetch: 2
  random_scale_crop: false
model:
  width_mult: 0.25
  disp_init: 2.5
  explainability: false
  pose_input: cost_volume
  cost_radius: 8
loss:
  ssim_weight: 0.85
  automask: true
  min_reprojection: true
  smoothness: edge_aware
  smooth_weight: 0.001
  validity_mask: true
optim:
  batch_size: 4
  lr: 5.0e-4
  schedule: step
  step_size: 2500
  gamma: 0.3  # the cut to 1.5e-4: two seeds' mean 0.1839 against 0.1844 at 0.1, the demo 0.1859 against 0.1879 (EXPERIMENTS §30)
  ema_decay: 0.998  # capped by the warm-up (1 + n) / (10 + n) until step 4490: the last ~n / 9 steps averaged (EXPERIMENTS §28)
train:
  steps: 3500
  seed: 0
  device: auto
  log_every: 50
  image_every: 500
  val_every: 500
  checkpoint_every: 500
  keep_last: 2
