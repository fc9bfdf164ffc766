# Sequences written by `scripts/geoyolo synth` (ideal pinhole, Kinect-like depth).
base: algorithm.yaml        # the algorithm settings; below: this camera and what differs
camera:
  name: synthetic
  width: 640
  height: 480
  fx: 525.0
  fy: 525.0
  cx: 319.5
  cy: 239.5
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  fps: 30
depth:
  encoding: 16UC1
  factor: 5000
  max_depth_m: 0
dataset:
  max_association_dt_s: 0.02
  groundtruth_frame: camera
tracking:
  close_depth_m: 4.0       # depth trusted like stereo below this (ORB-SLAM's ThDepth)
