# The real-data experiment (README, "On real frames"): the paper's network at
# 128 x 416 on the one real drive in ../shared/data (2011_09_26_drive_0013),
# trained on the 3-frame snippets of frames 0..99 only, evaluated with the
# Eigen protocol on its 9 Eigen test frames 100..140. One drive: it shows
# whether the method learns real structure here, not how it generalises.
# Sized for a run of at most 60 minutes on a 2-core CPU (about 1.1 s a step
# for the full network at batch 4: 3000 steps).
data:
  root: data/drive0013_3
  seq_length: 3
  height: 128
  width: 416
  num_workers: 1
  random_scale_crop: true
model:
  width_mult: 1.0
  explainability: true
loss:
  smooth_weight: 0.5
  exp_weight: 0.2
  validity_mask: true
optim:
  batch_size: 4
  lr: 2.0e-4
train:
  steps: 3000
  seed: 0
  device: auto
  out_dir: runs/drive0013
  log_every: 50
  image_every: 500
  val_every: 0
  checkpoint_every: 500
  keep_last: 2
