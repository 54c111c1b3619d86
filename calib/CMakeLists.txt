# pthead_calib: the calibration math (pure, seeded) and the session/result
# file formats, on base alone: no OpenCV, so that a process that solves
# measured points loads none.
# pthead_calib_images: chessboard detection and scene features (OpenCV) and
# sessions of image files (pthead_image): BuildProblem for sessions of images.
add_library(pthead_calib
  src/camera_model.cc
  src/closed_form.cc
  src/compare.cc
  src/exports.cc
  src/files.cc
  src/json_io.cc
  src/kinematics.cc
  src/planning.cc
  src/pointing.cc
  src/problem.cc
  src/quality.cc
  src/rigid.cc
  src/scene_check.cc
  src/scene_result.cc
  src/scene_solver.cc
  src/solver.cc
  src/verify.cc)
add_library(pthead::calib ALIAS pthead_calib)
target_include_directories(pthead_calib PUBLIC include)
target_link_libraries(pthead_calib
  PUBLIC pthead::base Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE Ceres::ceres Threads::Threads)
pthead_warnings(pthead_calib)

add_library(pthead_calib_images src/detect.cc src/features.cc src/images.cc src/scene.cc)
add_library(pthead::calib_images ALIAS pthead_calib_images)
target_link_libraries(pthead_calib_images
  PUBLIC pthead::calib pthead::image opencv_core
  PRIVATE opencv_imgproc opencv_calib3d opencv_features2d Threads::Threads)
pthead_warnings(pthead_calib_images)
