# pthead_calib: the calibration math (pure, seeded), chessboard detection and
# the session/result file formats. Depends on base and image (image files are
# read into views through it).
add_library(pthead_calib
  src/camera_model.cc
  src/closed_form.cc
  src/detect.cc
  src/exports.cc
  src/files.cc
  src/image_file.cc
  src/json_io.cc
  src/kinematics.cc
  src/planning.cc
  src/pointing.cc
  src/problem.cc
  src/rigid.cc
  src/solver.cc
  src/verify.cc)
add_library(pthead::calib ALIAS pthead_calib)
target_include_directories(pthead_calib PUBLIC include)
target_link_libraries(pthead_calib
  PUBLIC pthead::base pthead::image Eigen3::Eigen opencv_core nlohmann_json::nlohmann_json
  PRIVATE Ceres::ceres yaml-cpp opencv_imgproc opencv_calib3d Threads::Threads)
pthead_warnings(pthead_calib)
