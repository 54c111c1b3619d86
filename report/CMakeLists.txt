# pthead_report: the HTML report of a calibration or a verification, its
# annotated views drawn with OpenCV and its charts with Cairo.
add_library(pthead_report src/report.cc src/charts.cc)
add_library(pthead::report ALIAS pthead_report)
target_include_directories(pthead_report PUBLIC include)
target_link_libraries(pthead_report
  PUBLIC pthead::calib pthead::calib_images opencv_core
  PRIVATE pthead::image opencv_imgproc PkgConfig::CAIRO)
pthead_warnings(pthead_report)
