# Table 1, "CS + K": start from the Cityscapes run's checkpoint, fine-tune on
# KITTI raw (Eigen split). train.init_checkpoint loads the networks only
# (a fresh optimizer and step count).
data:
  root: data/kitti_3
  seq_length: 3
  height: 128
  width: 416
  random_scale_crop: true
model:
  width_mult: 1.0
  explainability: true
loss:
  smooth_weight: 0.5
  exp_weight: 0.2
optim:
  batch_size: 4
  lr: 2.0e-4
train:
  steps: 100000
  init_checkpoint: runs/cityscapes/best.pt
  out_dir: runs/cityscapes_kitti
  log_every: 100
  val_every: 5000
  checkpoint_every: 5000
