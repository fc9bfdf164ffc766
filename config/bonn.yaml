# Bonn RGB-D Dynamic (ASUS Xtion Pro Live). groundtruth.txt holds mocap
# marker poses: evaluate with --bonn-gt (converted to camera poses).
base: algorithm.yaml        # the algorithm settings; below: this camera and what differs
camera:
  name: bonn
  width: 640
  height: 480
  fx: 542.822841
  fy: 542.576870
  cx: 315.593520
  cy: 237.756098
  distortion: [0.039903, -0.099343, -0.000730, -0.000144, 0.0]  # k1 k2 p1 p2 k3
  fps: 30
depth:
  encoding: 16UC1
  factor: 5000
  max_depth_m: 0
dataset:
  max_association_dt_s: 0.02
  groundtruth_frame: bonn_marker
tracking:
  motion_prior_sigma_m: 0.02    # constant-velocity prior in pose optimization, per frame:
  motion_prior_sigma_deg: 1.0   # damps the sideways-shift-and-turn jitter when people hide the near scene
