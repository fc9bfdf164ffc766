# TUM RGB-D freiburg1 (Kinect). Calibration from the TUM benchmark page; the
# PNG images are not undistorted, so the distortion is applied.
base: algorithm.yaml        # the algorithm settings; below: this camera and what differs
camera:
  name: tum_fr1
  width: 640
  height: 480
  fx: 517.306408
  fy: 516.469215
  cx: 318.643040
  cy: 255.313989
  distortion: [0.262383, -0.953104, -0.005358, 0.002628, 1.163314]  # k1 k2 p1 p2 k3
  fps: 30
depth:
  encoding: 16UC1      # PNG folders; the official rosbags carry 32FC1 metres
  factor: 5000         # raw units per metre
  max_depth_m: 0       # 0 = keep every reading
dataset:
  max_association_dt_s: 0.02
  groundtruth_frame: camera
