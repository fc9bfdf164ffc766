cmake_minimum_required(VERSION 3.16)
project(geoyolo_slam LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra)

find_package(catkin REQUIRED COMPONENTS
  roscpp rosbag rosbag_storage rostime roscpp_serialization std_msgs sensor_msgs geometry_msgs nav_msgs tf2_msgs tf2_ros message_filters nodelet pluginlib
  visualization_msgs std_srvs diagnostic_msgs roslib topic_tools message_generation)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d dnn)
find_package(yaml-cpp REQUIRED)
find_package(Ceres REQUIRED)
find_package(PCL 1.10 REQUIRED COMPONENTS common io filters kdtree search octree)
find_package(octomap REQUIRED)

add_message_files(FILES ObjectInstance.msg ObjectMasks.msg RunState.msg ObjectState.msg Keyframe.msg DenseKeyframe.msg
  MapUpdate.msg MapSnapshot.msg LoopEvent.msg)
add_service_files(FILES GetMapSnapshot.srv SaveMap.srv)
generate_messages(DEPENDENCIES std_msgs sensor_msgs geometry_msgs)

catkin_package(
  INCLUDE_DIRS include
  LIBRARIES geoyolo_core geoyolo_dense
  CATKIN_DEPENDS message_runtime roscpp std_msgs sensor_msgs geometry_msgs nav_msgs visualization_msgs nodelet
)

# ---------------------------------------------------------------------------
# ROS-free core library: never includes a ROS header.
add_library(geoyolo_core
  src/io/atomic_file.cpp
  src/io/cloud_stream.cpp
  src/io/cloud_lod.cpp
  src/io/camera_config.cpp
  src/io/depth.cpp
  src/io/image_folder.cpp
  src/io/trajectory_io.cpp
  src/io/tum_dataset.cpp
  src/eval/trajectory_eval.cpp
  src/synth/scene.cpp
  src/synth/renderer.cpp
  src/synth/sequence.cpp
  src/common/timing.cpp
  src/common/yaml_read.cpp
  src/camera/pinhole_camera.cpp
  src/camera/camera_config.cpp
  src/features/orb_extractor.cpp
  src/features/pattern_learning.cpp
  src/features/feature_set.cpp
  src/map/map_point.cpp
  src/map/keyframe.cpp
  src/map/map.cpp
  src/matching/orb_matcher.cpp
  src/place/vocabulary.cpp
  src/place/training_images.cpp
  src/place/keyframe_database.cpp
  src/optimization/pose_optimizer.cpp
  src/optimization/ba_terms.cpp
  src/optimization/local_bundle_adjustment.cpp
  src/optimization/pose_graph.cpp
  src/mapping/local_mapper.cpp
  src/mapping/loop_detector.cpp
  src/mapping/loop_correction.cpp
  src/mapping/map_file.cpp
  src/mapping/map_sync.cpp
  src/mapping/mapping_server.cpp
  src/tracking/tracker.cpp
  src/system/slam_config.cpp
  src/system/slam_system.cpp
  src/system/frame_pipeline.cpp
  src/detection/segmentation.cpp
  src/detection/yolo_segmenter.cpp
  src/detection/onnx_shape.cpp
  src/detection/mask_source.cpp
  src/dynamics/motion_check.cpp
)
target_include_directories(geoyolo_core PUBLIC include ${OpenCV_INCLUDE_DIRS})
target_link_libraries(geoyolo_core PUBLIC Eigen3::Eigen ${OpenCV_LIBS} yaml-cpp Ceres::ceres)

# Dense static mapping (docs/architecture.md 8): PCL + OctoMap, still ROS-free.
add_library(geoyolo_dense
  src/dense/restoration.cpp
  src/dense/dense_mapper.cpp
  src/dense/dense_config.cpp
  src/dense/dense_eval.cpp
  src/dense/point_picker.cpp
)
target_include_directories(geoyolo_dense PUBLIC include ${PCL_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
target_compile_definitions(geoyolo_dense PUBLIC ${PCL_DEFINITIONS})
target_link_libraries(geoyolo_dense PUBLIC geoyolo_core ${PCL_LIBRARIES} ${OCTOMAP_LIBRARIES})

# Operator archive (docs/archive.md): accounts, audit log, run catalogue over
# SQLite (embedded) or MariaDB / MySQL (a shared server); Argon2id from libsodium.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ARCHIVE_DEPS REQUIRED IMPORTED_TARGET sqlite3 libsodium libmariadb)
add_library(geoyolo_archive
  src/archive/database.cpp
  src/archive/sqlite_database.cpp
  src/archive/mariadb_database.cpp
  src/archive/schema.cpp
  src/archive/audit_log.cpp
  src/archive/accounts.cpp
  src/archive/catalogue.cpp
  src/archive/archive.cpp
)
target_include_directories(geoyolo_archive PUBLIC include)
target_link_libraries(geoyolo_archive PUBLIC geoyolo_core PRIVATE PkgConfig::ARCHIVE_DEPS)
add_executable(geoyolo_archive_tool src/tools/archive_main.cpp)
set_target_properties(geoyolo_archive_tool PROPERTIES OUTPUT_NAME geoyolo_archive)
target_link_libraries(geoyolo_archive_tool geoyolo_archive)
add_executable(geoyolo_bench_archive src/tools/bench_archive_main.cpp)
target_link_libraries(geoyolo_bench_archive geoyolo_archive)

# Command-line tools over the core.
add_executable(geoyolo_evaluate src/tools/evaluate_main.cpp)
target_link_libraries(geoyolo_evaluate geoyolo_core)
add_executable(geoyolo_train_vocabulary src/tools/train_vocabulary_main.cpp)
target_link_libraries(geoyolo_train_vocabulary geoyolo_core)
add_executable(geoyolo_bench_loop src/tools/bench_loop_main.cpp)
target_link_libraries(geoyolo_bench_loop geoyolo_core)
add_executable(geoyolo_synth src/tools/synth_main.cpp)
target_link_libraries(geoyolo_synth geoyolo_core)
add_executable(geoyolo_detect src/tools/detect_main.cpp)
target_link_libraries(geoyolo_detect geoyolo_core)
add_executable(geoyolo_bench_orb src/tools/bench_orb_main.cpp)
target_link_libraries(geoyolo_bench_orb geoyolo_core)
add_executable(geoyolo_bench_dense src/tools/bench_dense_main.cpp)
target_link_libraries(geoyolo_bench_dense geoyolo_dense)
add_executable(geoyolo_bench_inpaint src/tools/bench_inpaint_main.cpp)
target_link_libraries(geoyolo_bench_inpaint geoyolo_dense)
add_executable(geoyolo_bench_pick src/tools/bench_pick_main.cpp)
target_link_libraries(geoyolo_bench_pick geoyolo_dense)
add_executable(geoyolo_convert_cloud src/tools/convert_cloud_main.cpp)
target_link_libraries(geoyolo_convert_cloud geoyolo_dense)
add_executable(geoyolo_learn_orb_pattern src/tools/learn_orb_pattern_main.cpp)
target_link_libraries(geoyolo_learn_orb_pattern geoyolo_core)


# ---------------------------------------------------------------------------
# ROS layer: thin tools and nodes.
# Bags and sensor_msgs conversions without roscpp: rosbag's storage library
# only, so that geoyolo_run reads bags without the ROS node libraries.
add_library(geoyolo_bag src/ros/sensor_conversions.cpp src/ros/bag_frame_source.cpp src/ros/tum_bag_writer.cpp)
target_include_directories(geoyolo_bag PUBLIC include ${catkin_INCLUDE_DIRS})
target_link_libraries(geoyolo_bag geoyolo_core ${rosbag_storage_LIBRARIES} ${rostime_LIBRARIES}
  ${roscpp_serialization_LIBRARIES})
add_library(geoyolo_ros src/ros/masks_msg.cpp src/ros/keyframe_msg.cpp src/ros/camera_info.cpp src/ros/loop_msgs.cpp)
target_include_directories(geoyolo_ros PUBLIC include ${catkin_INCLUDE_DIRS})
target_link_libraries(geoyolo_ros geoyolo_bag geoyolo_core ${catkin_LIBRARIES})
add_dependencies(geoyolo_ros ${PROJECT_NAME}_generate_messages_cpp ${catkin_EXPORTED_TARGETS})

add_executable(geoyolo_to_bag src/ros/to_bag_main.cpp)
target_link_libraries(geoyolo_to_bag geoyolo_bag)
add_library(geoyolo_slam_ros src/ros/slam_ros.cpp)
target_link_libraries(geoyolo_slam_ros geoyolo_ros)
add_library(geoyolo_mapping_ros src/ros/mapping_ros.cpp)
target_link_libraries(geoyolo_mapping_ros geoyolo_ros)
add_library(geoyolo_dense_ros src/ros/dense_ros.cpp src/ros/map_msgs.cpp)
target_link_libraries(geoyolo_dense_ros geoyolo_ros geoyolo_dense)
add_library(geoyolo_detection_ros src/ros/detection_ros.cpp)
target_link_libraries(geoyolo_detection_ros geoyolo_ros)
add_library(geoyolo_nodelets src/ros/slam_nodelet.cpp)
target_link_libraries(geoyolo_nodelets geoyolo_slam_ros geoyolo_mapping_ros geoyolo_dense_ros geoyolo_detection_ros)
add_executable(local_mapping_node src/ros/local_mapping_node_main.cpp)
target_link_libraries(local_mapping_node geoyolo_mapping_ros)
add_executable(dense_mapping_node src/ros/dense_node_main.cpp)
target_link_libraries(dense_mapping_node geoyolo_dense_ros)
add_executable(slam_node src/ros/slam_node_main.cpp)
target_link_libraries(slam_node geoyolo_slam_ros)
add_executable(detection_node src/ros/detection_node.cpp)
target_link_libraries(detection_node geoyolo_detection_ros)
add_executable(measure_node src/ros/measure_node.cpp src/ros/measure_ros.cpp)
target_link_libraries(measure_node geoyolo_dense_ros)
add_executable(map_viewer_node src/ros/map_viewer_node.cpp src/ros/map_viewer_ros.cpp)
target_link_libraries(map_viewer_node geoyolo_dense_ros)
add_executable(link_relay_node src/ros/link_relay_node.cpp src/ros/link_relay.cpp)
target_link_libraries(link_relay_node geoyolo_ros)
add_executable(player_node src/ros/player_node.cpp)
target_link_libraries(player_node geoyolo_ros)
add_dependencies(player_node ${PROJECT_NAME}_generate_messages_cpp)

# rviz panel "GeoYOLO run" (docs/architecture.md 9, run control). Its request logic is
# a library of its own, free of Qt and ROS, tested alone.
add_library(geoyolo_run_request src/rviz/run_request.cpp)
target_include_directories(geoyolo_run_request PUBLIC include)
add_library(geoyolo_archive_link src/rviz/archive_link.cpp)
target_link_libraries(geoyolo_archive_link PUBLIC geoyolo_run_request geoyolo_archive)
find_package(rviz QUIET)
find_package(Qt5 QUIET COMPONENTS Widgets)
if(rviz_FOUND AND Qt5Widgets_FOUND)
  add_library(geoyolo_rviz_panel src/rviz/run_panel.cpp src/rviz/run_panel.h src/rviz/archive_dialogs.cpp
              src/rviz/archive_dialogs.h)
  set_target_properties(geoyolo_rviz_panel PROPERTIES AUTOMOC ON)
  target_include_directories(geoyolo_rviz_panel PUBLIC ${catkin_INCLUDE_DIRS} ${rviz_INCLUDE_DIRS})
  target_link_libraries(geoyolo_rviz_panel geoyolo_archive_link ${rviz_LIBRARIES} Qt5::Widgets ${catkin_LIBRARIES})
  add_dependencies(geoyolo_rviz_panel ${PROJECT_NAME}_generate_messages_cpp)
  install(TARGETS geoyolo_rviz_panel LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
  install(FILES rviz_plugins.xml DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
else()
  message(WARNING "rviz or Qt5 development files not found (apt-get install librviz-dev): the run panel is not built")
endif()

# The default ORB vocabulary (docs/loop_closing.md): trained by the build from
# the images in ../shared/data (4 s), never committed (the repository holds
# no data and nothing derived from it). Without the data there is none, and
# relocalization tries the recent keyframes only.
if(DEFINED ENV{GEOYOLO_SHARED_DIR})
  set(GEOYOLO_SHARED_DIR "$ENV{GEOYOLO_SHARED_DIR}")
else()
  # REALPATH: the package is reached through the workspace's symlink.
  get_filename_component(repo_dir "${PROJECT_SOURCE_DIR}" REALPATH)
  get_filename_component(GEOYOLO_SHARED_DIR "${repo_dir}/../shared" ABSOLUTE)
endif()
set(vocabulary_file "${CATKIN_DEVEL_PREFIX}/share/${PROJECT_NAME}/orb_vocabulary_k10_l4.bin")
set(vocabulary_dirs "")
foreach(d rgbd_bonn_crowd_300 rgbd_bonn_crowd_300_499 tum_fr3_sitting_xyz_rgb20)
  if(IS_DIRECTORY "${GEOYOLO_SHARED_DIR}/data/${d}/rgb")
    list(APPEND vocabulary_dirs "${GEOYOLO_SHARED_DIR}/data/${d}")
  endif()
endforeach()
if(vocabulary_dirs)
  add_custom_command(OUTPUT "${vocabulary_file}"
    COMMAND geoyolo_train_vocabulary ${vocabulary_dirs} --out "${vocabulary_file}" --branching 10 --levels 4 --step 5 --seed 1
    DEPENDS geoyolo_train_vocabulary
    COMMENT "Training the default ORB vocabulary from ${GEOYOLO_SHARED_DIR}/data")
  add_custom_target(geoyolo_vocabulary ALL DEPENDS "${vocabulary_file}")
  set_source_files_properties(src/system/slam_config.cpp PROPERTIES
    COMPILE_DEFINITIONS GEOYOLO_DEFAULT_VOCABULARY="${vocabulary_file}")
else()
  message(STATUS "geoyolo_slam: no ${GEOYOLO_SHARED_DIR}/data: no default ORB vocabulary")
endif()

# The single-process runner reads folders (core) and bags (ROS layer).
add_executable(geoyolo_run src/tools/run_main.cpp)
target_link_libraries(geoyolo_run geoyolo_bag geoyolo_dense)

install(TARGETS geoyolo_core geoyolo_bag geoyolo_ros geoyolo_slam_ros geoyolo_mapping_ros geoyolo_dense_ros geoyolo_detection_ros geoyolo_nodelets slam_node local_mapping_node player_node detection_node
  dense_mapping_node measure_node map_viewer_node link_relay_node
  geoyolo_evaluate geoyolo_train_vocabulary geoyolo_bench_loop geoyolo_synth geoyolo_run geoyolo_to_bag geoyolo_learn_orb_pattern geoyolo_bench_orb geoyolo_detect
  geoyolo_bench_dense geoyolo_bench_inpaint geoyolo_bench_pick geoyolo_convert_cloud geoyolo_dense
  geoyolo_archive geoyolo_archive_tool geoyolo_bench_archive geoyolo_archive_link geoyolo_run_request
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY include/ DESTINATION ${CATKIN_GLOBAL_INCLUDE_DESTINATION})
install(DIRECTORY config launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
install(FILES nodelet_plugins.xml DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

# ---------------------------------------------------------------------------
if(CATKIN_ENABLE_TESTING)
  # Real data shared with the project: GEOYOLO_SHARED_DIR, set above.
  set(test_defs GEOYOLO_SHARED_DIR="${GEOYOLO_SHARED_DIR}"
                GEOYOLO_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config"
                GEOYOLO_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts"
                GEOYOLO_BIN_DIR="${CATKIN_DEVEL_PREFIX}/lib/${PROJECT_NAME}")
  foreach(t test_io test_eval test_synth test_optimization test_features test_slam test_detection test_dynamics test_place)
    catkin_add_gtest(${t} test/${t}.cpp test/test_support.cpp)
    target_link_libraries(${t} geoyolo_core ${OpenCV_LIBS} gtest_main)
    target_compile_definitions(${t} PRIVATE ${test_defs})
  endforeach()
  # The layer order of the sources (no library: it reads the include lines).
  catkin_add_gtest(test_layers test/test_layers.cpp)
  target_link_libraries(test_layers gtest_main)
  target_compile_definitions(test_layers PRIVATE GEOYOLO_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             GEOYOLO_BIN_DIR="${CATKIN_DEVEL_PREFIX}/lib/${PROJECT_NAME}")
  add_dependencies(test_layers geoyolo_run)  # it reads the runner's libraries
  catkin_add_gtest(test_cloud_stream test/test_cloud_stream.cpp test/test_support.cpp)
  target_link_libraries(test_cloud_stream geoyolo_dense gtest_main)
  target_compile_definitions(test_cloud_stream PRIVATE ${test_defs})
  add_dependencies(test_cloud_stream geoyolo_convert_cloud)
  catkin_add_gtest(test_dense test/test_dense.cpp test/test_support.cpp)
  target_link_libraries(test_dense geoyolo_dense ${OpenCV_LIBS} gtest_main)
  target_compile_definitions(test_dense PRIVATE ${test_defs})
  add_dependencies(test_dense geoyolo_run)  # the Ctrl-C test runs it
  find_package(rostest REQUIRED)
  # Every launch file parses and names existing packages, nodes and args.
  find_package(roslaunch REQUIRED)
  roslaunch_add_file_check(launch IGNORE_UNSET_ARGS)
  add_rostest_gtest(test_ros_graph test/rostest/lockstep_synthetic.test test/test_ros_graph.cpp)
  target_link_libraries(test_ros_graph geoyolo_ros gtest)
  add_dependencies(tests test_ros_graph)
  add_rostest(test/rostest/lockstep_dynamic.test DEPENDENCIES test_ros_graph)
  add_rostest(test/rostest/lockstep_split.test DEPENDENCIES test_ros_graph)
  add_rostest(test/rostest/local_mapping_respawn.test DEPENDENCIES test_ros_graph)
  add_rostest(test/rostest/dense_respawn.test DEPENDENCIES test_ros_graph)
  add_rostest(test/rostest/detection_loss.test DEPENDENCIES test_ros_graph)
  add_rostest(test/rostest/realtime_keyframe_masks.test DEPENDENCIES test_ros_graph)
  add_rostest(test/rostest/live_crowd.test DEPENDENCIES test_ros_graph)
  add_rostest_gtest(test_detection_node test/rostest/detection_node.test test/test_detection_node.cpp test/test_support.cpp)
  target_link_libraries(test_detection_node geoyolo_ros gtest)
  target_compile_definitions(test_detection_node PRIVATE ${test_defs})
  add_dependencies(tests test_detection_node)
  add_rostest_gtest(test_measure_node test/rostest/measure_node.test test/test_measure_node.cpp)
  target_link_libraries(test_measure_node geoyolo_ros gtest)
  add_dependencies(test_measure_node measure_node)
  add_dependencies(tests test_measure_node)
  add_rostest_gtest(test_map_viewer test/rostest/map_viewer.test test/test_map_viewer.cpp test/test_support.cpp)
  target_link_libraries(test_map_viewer geoyolo_ros geoyolo_dense gtest)
  target_compile_definitions(test_map_viewer PRIVATE ${test_defs})
  add_dependencies(test_map_viewer map_viewer_node measure_node)
  add_dependencies(tests test_map_viewer)
  add_rostest(test/rostest/dense_save.test DEPENDENCIES test_map_viewer dense_mapping_node)
  add_rostest_gtest(test_link_relay test/rostest/link_relay.test test/test_link_relay.cpp)
  target_link_libraries(test_link_relay ${catkin_LIBRARIES} gtest)
  add_dependencies(test_link_relay link_relay_node)
  add_dependencies(tests test_link_relay)
  if(TARGET geoyolo_rviz_panel)
    add_rostest_gtest(test_run_panel test/rostest/run_panel.test test/test_run_panel.cpp test/test_support.cpp)
    target_include_directories(test_run_panel PRIVATE src/rviz)
    target_link_libraries(test_run_panel geoyolo_rviz_panel geoyolo_core gtest)
    target_compile_definitions(test_run_panel PRIVATE ${test_defs})
    add_dependencies(test_run_panel slam_node local_mapping_node dense_mapping_node player_node measure_node)
    add_dependencies(tests test_run_panel)
  endif()
  catkin_add_gtest(test_run_request test/test_run_request.cpp test/test_support.cpp)
  target_link_libraries(test_run_request geoyolo_archive_link geoyolo_core gtest_main)
  target_compile_definitions(test_run_request PRIVATE ${test_defs})
  # The operator archive on both back-ends (a throwaway MariaDB server).
  catkin_add_gtest(test_archive test/test_archive.cpp test/archive_server.cpp test/test_support.cpp)
  target_link_libraries(test_archive geoyolo_archive gtest_main)
  target_compile_definitions(test_archive PRIVATE ${test_defs})
  add_dependencies(test_archive geoyolo_archive_tool)
  catkin_add_gtest(test_to_bag test/test_to_bag.cpp test/test_support.cpp)
  target_link_libraries(test_to_bag geoyolo_ros gtest_main)
  target_compile_definitions(test_to_bag PRIVATE ${test_defs})
endif()
