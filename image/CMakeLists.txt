# pthead_image: PNG, JPEG and PNM files to and from cv::Mat, with libpng and
# libjpeg-turbo rather than OpenCV's imgcodecs, which loads some 115 shared
# libraries (GDAL and its dependencies) into every process that links it.
# Image files are read with their size checked against their header first
# (header.h, header-only, which the drivers use for MJPEG frames too).
# Depends on nothing of ours but base.
add_library(pthead_image src/codec.cc src/file.cc)
add_library(pthead::image ALIAS pthead_image)
target_include_directories(pthead_image PUBLIC include)
target_link_libraries(pthead_image PUBLIC pthead::base opencv_core PRIVATE PNG::PNG JPEG::JPEG)
pthead_warnings(pthead_image)
