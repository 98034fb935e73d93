# The paper's depth setting (Zhou et al. 2017, Sec. 4; PROTOCOLS.md 3-4):
# 3-frame snippets of KITTI raw (Eigen split) at 128 x 416, batch 4, Adam 2e-4.
# Prepare the data first:
#   sfmlearner prepare --dataset kitti_raw_eigen --input KITTI_RAW --output data/kitti_3 \
#     --test-scenes ../shared/data/splits/eigen/test_scenes.txt \
#     --static-frames ../shared/data/splits/static_frames.txt
data:
  root: data/kitti_3
  seq_length: 3
  height: 128
  width: 416
  random_scale_crop: true
model:
  width_mult: 1.0
  batch_norm: false
  explainability: true
loss:
  num_scales: 4
  smooth_weight: 0.5
  exp_weight: 0.2
optim:
  batch_size: 4
  lr: 2.0e-4
  beta1: 0.9
  beta2: 0.999
train:
  steps: 200000
  seed: 0
  device: auto
  out_dir: runs/kitti_depth
  log_every: 100
  image_every: 2000
  val_every: 5000
  checkpoint_every: 5000
  keep_last: 3
