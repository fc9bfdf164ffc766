# The algorithm's settings, once. Each dataset's config (bonn.yaml, tum_fr*.yaml,
# synthetic.yaml) names this file as its `base:` and holds its camera and only
# the settings that differ; a key there replaces the one here. A config of
# your own can do the same (`base: /path/to/config/algorithm.yaml`), or copy
# everything. An unknown key or section is an error naming the file and key.
orb:
  n_features: 1000         # per frame
  scale_factor: 1.2
  n_levels: 8
  fast_threshold_high: 20
  fast_threshold_low: 7
tracking:
  close_depth_m: 3.0       # depth trusted like stereo below this (ORB-SLAM's ThDepth)
  motion_prior_sigma_m: 0       # constant-velocity prior in pose optimization, per frame (0 and 0: none;
  motion_prior_sigma_deg: 0     # on for Bonn, see bonn.yaml and docs/crowds.md)
  motion_prior_smoothing: 0.3   # weight of the last motion in the prior's velocity
  min_init_features: 300   # static features with depth (people left out) to start the map
  min_inliers: 30
  restart_after_lost_frames: 5 # lost this long and not relocalized: a new map at the last pose (0: never)
  max_frames_between_keyframes: 30
  keyframe_ref_ratio: 0.75
  lockstep_mapping_busy_frames: 0
  provisional_points_frames: 15 # real-time mode: new keyframe points unused until its masks come (at most N frames)
  provisional_triangulated: true # real-time mode: points local mapping triangulates from a keyframe whose masks are
                                #   due are not tracked until they come either (docs/crowds.md, sessions 20-21)
  observe_late_points: true     # points local mapping makes from a keyframe after its masks came get its observation
  refine_recent_frames: true    # split / threaded local mapping: frames tracked while it worked on a keyframe are posed
                                #   again against its answer (docs/crowds.md, session 22)
  refine_final_frames: true     # at the end of a run every frame is posed again against the map as it is then
                                #   (docs/crowds.md, session 26)
  refine_final_kept_frames: 1800  # the frames whose matches wait for the end (60 s at 30 Hz, 25-50 MB); older ones are
                                #   posed again as they leave
  refine_final_sigma_m: 0.02    # in that pass each frame is held near its pose through its reference keyframe, motion
  refine_final_sigma_deg: 1.0   #   prior or not (0: not held; docs/crowds.md, session 27)
  busy_mapping_max_queued: -1   # local mapping busy: a needed keyframe only while fewer than N wait besides the one
                                #   it works on (ORB-SLAM3: 3; -1: no bound; docs/crowds.md, session 22)
  provisional_only_with_people: true # real-time mode: new points wait only while the newest masked keyframe (at most
                                #   provisional_points_frames old) had a moving or undecided person / animal
  check_unsegmented_keyframes: true # real-time mode: a keyframe whose masks do not come has its points judged from
                                #   the nearest keyframe whose masks did (docs/crowds.md, session 16)
  relocalization_candidates: 20          # newest keyframes tried after a loss
  relocalization_database_candidates: 10 # and before them, the keyframes most like the frame (place.vocabulary)
place:
  vocabulary: default      # ORB vocabulary for place recognition: default (trained by the build from
                           #   ../shared/data; $GEOYOLO_VOCABULARY overrides), none, or a file
                           #   (relative to this config's folder); docs/loop_closing.md
loop:
  enabled: true            # loop detection after local mapping (needs place.vocabulary); docs/loop_closing.md
  correct: true            # correct the map at each loop (essential graph; false: only report them)
  global_ba: true          # then a global BA of the whole map (docs/loop_closing.md)
  global_ba_max_keyframes: 150  #   not on a larger map (0: no bound)
  global_ba_factors: true  #   with the back-end factors of local BA (backend.*; docs/backend.md)
  global_ba_thread: true   #   in its own thread in the live modes (lockstep: local mapping's thread)
  consistency: 3           # keyframes in a row whose candidate groups agree before one is verified
  min_keyframes_between: 10
  min_matches: 20          # descriptor matches with the candidate's points, before SE(3) RANSAC
  min_inliers: 20          # RANSAC inliers
  min_projected: 200       # inliers after the guided search by projection (40 let through a loop seen
                           #   from an image corner, 0.1 m off: docs/loop_closing.md)
  ransac_iterations: 200
mapping:
  bundle_adjustment: true
  ba_threads: 2
  ba_first_iterations: 5       # local BA: Levenberg-Marquardt iterations with Huber kernels, then
  ba_second_iterations: 10     #   after outlier removal (ORB-SLAM's 5 + 10)
  ba_function_tolerance: 3.0e-4 #   a round stops once an iteration gains less than this share of the cost
                               #   (Ceres' 1e-6: 9 iterations live, 5 with this; docs/crowds.md session 23)
  ba_max_local_keyframes: 20   # local BA window: kf + best covisible (0: all)
  ba_max_fixed_keyframes: 20   # fixed poses around it, most shared points first (0: all)
backend:                       # factors of local BA beyond reprojection (DESIGN.md 7; docs/backend.md: on, Bonn
                               #   300-499 0.0186 -> 0.0154 m lockstep, live median 0.0230 -> 0.0209 m)
  rigid_segments: true         # e_s: point pairs on objects judged static keep their measured segment
  rigid_prior_dynamic: false   #   people and animals too (no rigid bodies, even standing still)
  rigid_pairs_per_object: 6    #   per object and pair of consecutive keyframes that see it
  rigid_min_separation_m: 0.1
  max_rigid_factors: 300       #   per local BA
  epipolar: true               # e_d: Sampson distance of keyframe matches that gave no point (no depth,
                               #   no parallax)
  max_epipolar_factors: 300    #   per local BA (1000: the same ATE on the cut-depth sequences, 1.1-1.6x the time)
  time_reprojection_only: false  # benchmark: also solve each window without the factors, unwritten, and time
                               #   both (timing.csv mapping.local_ba_paired_*; bench backend --paired)
dynamics:
  mode: full                   # off | semantic | geometry | full
  epipolar_thresh_sigma: 3.0   # epipolar distance / keypoint level sigma
  depth_thresh_sigma: 6.0      # depth residual / Kinect sigma(z)
  reprojection_thresh_sigma: 6.0
  instance_outlier_ratio: 0.35 # object moving above this share of outlier matches
  min_matches: 4                # fewer object matches: no decision from that view
  mutual_matches: true         # object matches must be each other's best
  min_moving_outliers: 3       # a moving verdict needs this many outlier matches
  rigid_check_below_matches: 10 # below this many matches the outliers must fit one rigid motion (distinct corners)
  alpha: 0.9                   # p(z=d | m=d)
  beta: 0.9                    # p(z=s | m=s)
  moving_threshold: 0.5        # map points above are excluded
  window_frames: 10            # following dynamic window
  check_interval_frames: 1     # objects re-checked every frame (0: keyframes only)
  min_gap_frames: 5            # reference views at least this many frames back
  mask_margin_px: 4            # features this close to a mask (px) belong to it: outlines move with it
dense:                         # dense static map (docs/architecture.md 8)
  remove_moving: true          # false: fuse raw keyframes (the naive baseline)
  restore: true                # multi-view fill + edge-aware interpolation of removed pixels
  mask_dilation_px: 4
  source_keyframes: 6          # earlier keyframes warped into a keyframe's holes
  max_image_keyframes: 12      # keyframes whose images stay in memory
  max_cloud_keyframes: 30      # keyframes whose clouds follow pose updates (local BA moves 20); older ones are frozen (0: all)
  lambda_colour: 0.02          # W = 1 / (1 + lambda G), G = Sobel of grey (0..255)
  lambda_depth: 20.0           # the same with G of inverse depth (1/m per pixel)
  voxel_m: 0.02
  sor_k: 16
  sor_std: 2.0
  octomap_resolution_m: 0.05
  carve_cloud: true            # drop points whose OctoMap voxel later views saw through
  max_depth_m: 4.0
