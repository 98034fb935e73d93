# The paper's pose setting (Table 3): 5-frame snippets of KITTI odometry
# sequences 00-08 at 128 x 416. Sequences 09 and 10 are the test set.
#   sfmlearner prepare --dataset kitti_odom --input KITTI_ODOMETRY --output data/kitti_odom_5 --seq-length 5
data:
  root: data/kitti_odom_5
  seq_length: 5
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
  steps: 200000
  out_dir: runs/kitti_pose
  log_every: 100
  val_every: 5000
  checkpoint_every: 5000
