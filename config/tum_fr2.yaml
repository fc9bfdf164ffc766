# TUM RGB-D freiburg2 (Kinect).
base: algorithm.yaml        # the algorithm settings; below: this camera and what differs
camera:
  name: tum_fr2
  width: 640
  height: 480
  fx: 520.908620
  fy: 521.007327
  cx: 325.141442
  cy: 249.701764
  distortion: [0.231222, -0.784899, -0.003257, -0.000105, 0.917205]  # k1 k2 p1 p2 k3
  fps: 30
depth:
  encoding: 16UC1
  factor: 5000
  max_depth_m: 0
dataset:
  max_association_dt_s: 0.02
  groundtruth_frame: camera
