# Pre-training on Cityscapes (Table 1, "CS"): leftImg8bit_sequence, every
# second frame, resized to 171 x 416 and the bottom cropped to 128 x 416.
data:
  root: data/cityscapes_3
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
  out_dir: runs/cityscapes
  log_every: 100
  val_every: 5000
  checkpoint_every: 5000
