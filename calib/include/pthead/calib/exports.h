// A calibration in the formats users' stacks read (docs/files.md):
//   opencv  a cv::FileStorage YAML: image_width, image_height, camera_matrix,
//           distortion_coefficients (k1 k2 p1 p2 k3), camera_from_robot, rms_px
//   ros     the camera_info YAML of ROS's camera_calibration_parsers
//   tf      the hand-eye transform (the camera's optical frame in the robot
//           frame) as static_transform_publisher takes it, and a URDF joint
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "pthead/calib/files.h"
#include "pthead/result.h"

namespace pthead::calib {

enum class ExportFormat { kOpenCv, kRos, kTf };
std::string_view ToString(ExportFormat format);
std::optional<ExportFormat> ParseExportFormat(std::string_view name);
// "\"opencv\", \"ros\" or \"tf\"", for messages.
std::string ExportFormatNames();

struct ExportOptions {
  std::string camera_name = "pthead";                 // ros: camera_name
  std::string parent_frame = "pthead_robot";          // tf: the robot frame (the tilt platform)
  std::string child_frame = "pthead_camera_optical";  // tf: the camera's optical frame
};

// The file's text. kInvalidArgument for a name ROS would not take (empty,
// or other than letters, digits, '_' and '/').
Result<std::string> Export(const CalibrationFile& calibration, ExportFormat format,
                           const ExportOptions& options = {});

}  // namespace pthead::calib
