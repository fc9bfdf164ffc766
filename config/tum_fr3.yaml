# TUM RGB-D freiburg3 (Kinect): images already undistorted, zero distortion.
base: algorithm.yaml        # the algorithm settings; below: this camera and what differs
camera:
  name: tum_fr3
  width: 640
  height: 480
  fx: 535.4
  fy: 539.2
  cx: 320.1
  cy: 247.6
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  fps: 30
depth:
  encoding: 16UC1
  factor: 5000
  max_depth_m: 0
dataset:
  max_association_dt_s: 0.02
  groundtruth_frame: camera
