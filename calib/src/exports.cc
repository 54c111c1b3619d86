#include "pthead/calib/exports.h"

#include <Eigen/Geometry>
#include <cctype>
#include <cstdio>
#include <string>
#include <vector>

#include "pthead/names.h"

namespace pthead::calib {

namespace {
constexpr Named<ExportFormat> kExportFormats[] = {
    {ExportFormat::kOpenCv, "opencv"}, {ExportFormat::kRos, "ros"}, {ExportFormat::kTf, "tf"}};
}  // namespace

std::string_view ToString(ExportFormat format) { return NameOf(kExportFormats, format); }

std::optional<ExportFormat> ParseExportFormat(std::string_view name) {
  return ValueNamed(kExportFormats, name);
}

std::string ExportFormatNames() { return NamesOf(kExportFormats, NameList::kQuotedOr); }

namespace {

std::vector<double> Distortion(const Intrinsics& k) {
  return {k.distortion.begin(), k.distortion.end()};
}

// A double as OpenCV's FileStorage writes one: exact (17 digits), and with a
// decimal point or an exponent, so that it reads back as a real, not an int.
std::string Real(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.17g", v);
  std::string out = text;
  if (out.find_first_of(".eEn") == std::string::npos) out += ".";
  return out;
}

// A matrix as a YAML map after the line `head` ("key:"): its rows and cols
// (indented by `indent`), `extra` lines after them, and its entries row by
// row in a flow list (`pad` inside the brackets).
std::string YamlMatrix(const std::string& head, const std::string& indent, int rows, int cols,
                       const std::string& extra, const std::string& pad,
                       const std::vector<double>& data) {
  std::string out = head + "\n" + indent + "rows: " + std::to_string(rows) + "\n" + indent +
                    "cols: " + std::to_string(cols) + "\n" + extra + indent + "data: [" + pad;
  for (size_t i = 0; i < data.size(); ++i) out += (i > 0 ? ", " : "") + Real(data[i]);
  return out + pad + "]\n";
}

// A matrix in FileStorage's YAML: the !!opencv-matrix tag, its shape, its
// element type (d: double) and its entries row by row.
std::string OpenCvMatrix(const char* key, int rows, int cols, const std::vector<double>& data) {
  return YamlMatrix(std::string(key) + ": !!opencv-matrix", "   ", rows, cols, "   dt: d\n", " ",
                    data);
}

// OpenCV's FileStorage YAML (what cv::FileStorage writes and reads), by hand:
// the calibration's few members need no OpenCV in the process.
std::string OpenCv(const CalibrationFile& c) {
  const Solution& s = c.solution;
  const Intrinsics& k = s.calibration.intrinsics;
  const Rigid& X = s.calibration.camera_from_robot;
  std::string out = "%YAML:1.0\n---\n";
  out += "image_width: " + std::to_string(c.image_size.width) + "\n";
  out += "image_height: " + std::to_string(c.image_size.height) + "\n";
  out += OpenCvMatrix("camera_matrix", 3, 3, {k.ku, k.skew, k.u0, 0, k.kv, k.v0, 0, 0, 1});
  out += OpenCvMatrix("distortion_coefficients", 1, static_cast<int>(k.distortion.size()),
                      Distortion(k));
  std::vector<double> T;
  for (int r = 0; r < 3; ++r) {
    for (int col = 0; col < 3; ++col) T.push_back(X.R(r, col));
    T.push_back(X.t(r));
  }
  T.insert(T.end(), {0, 0, 0, 1});
  out += OpenCvMatrix("camera_from_robot", 4, 4, T);
  out += "rms_px: " + Real(s.report.rms_px) + "\n";
  return out;
}

// A matrix as ROS's camera_info YAML has it: rows, cols and the entries
// row by row, each exact (17 digits).
std::string RosMatrix(const char* key, int rows, int cols, const std::vector<double>& data) {
  return YamlMatrix(std::string(key) + ":", "  ", rows, cols, "", "", data);
}

// A name (CheckName: letters, digits, _ and /) as a YAML string: plain, as
// camera_calibration_parsers writes it, unless a reader would take it for a
// number, a boolean or null (YAML 1.1's words included).
std::string YamlName(const std::string& name) {
  std::string lower;
  for (char ch : name) lower += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  static const char* const kWords[] = {"y",     "yes", "n",   "no",   "true",
                                       "false", "on",  "off", "null", "~"};
  bool plain = !name.empty() && std::isalpha(static_cast<unsigned char>(name[0])) != 0;
  for (const char* w : kWords) plain = plain && lower != w;
  return plain ? name : "\"" + name + "\"";
}

// ROS's camera_info YAML (camera_calibration_parsers), by hand as well.
std::string Ros(const CalibrationFile& c, const ExportOptions& o) {
  const Intrinsics& k = c.solution.calibration.intrinsics;
  std::string out;
  out += "image_width: " + std::to_string(c.image_size.width) + "\n";
  out += "image_height: " + std::to_string(c.image_size.height) + "\n";
  out += "camera_name: " + YamlName(o.camera_name) + "\n";
  out += RosMatrix("camera_matrix", 3, 3, {k.ku, k.skew, k.u0, 0, k.kv, k.v0, 0, 0, 1});
  out += "distortion_model: plumb_bob\n";
  out += RosMatrix("distortion_coefficients", 1, 5, Distortion(k));
  out += RosMatrix("rectification_matrix", 3, 3, {1, 0, 0, 0, 1, 0, 0, 0, 1});
  // Monocular and unrectified: P is K with a zero fourth column.
  out +=
      RosMatrix("projection_matrix", 3, 4, {k.ku, k.skew, k.u0, 0, 0, k.kv, k.v0, 0, 0, 0, 1, 0});
  return out;
}

std::string Tf(const CalibrationFile& c, const ExportOptions& o) {
  const Rigid robot_from_camera = c.solution.calibration.camera_from_robot.Inverse();
  const Eigen::Quaterniond q(robot_from_camera.R);
  // URDF's rpy, in its smallest-angle form.
  const Eigen::Vector3d rpy = RollPitchYaw(robot_from_camera.R);
  const Eigen::Vector3d& t = robot_from_camera.t;
  char text[2048];
  std::snprintf(
      text, sizeof text,
      "# The hand-eye transform of a pthead calibration (%s): the pose of the camera's\n"
      "# optical frame (x right, y down, z forward) in the robot frame (the tilt\n"
      "# platform, conventions.md), i.e. robot_from_camera.\n"
      "# ROS 2:\n"
      "ros2 run tf2_ros static_transform_publisher --x %.9f --y %.9f --z %.9f --qx %.12f "
      "--qy %.12f --qz %.12f --qw %.12f --frame-id %s --child-frame-id %s\n"
      "# ROS 1 (x y z qx qy qz qw frame_id child_frame_id):\n"
      "rosrun tf2_ros static_transform_publisher %.9f %.9f %.9f %.12f %.12f %.12f %.12f %s %s\n"
      "# URDF:\n"
      "<joint name=\"%s_to_%s\" type=\"fixed\">\n"
      "  <parent link=\"%s\"/>\n"
      "  <child link=\"%s\"/>\n"
      "  <origin xyz=\"%.9f %.9f %.9f\" rpy=\"%.12f %.12f %.12f\"/>\n"
      "</joint>\n",
      c.created.c_str(), t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w(), o.parent_frame.c_str(),
      o.child_frame.c_str(), t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w(),
      o.parent_frame.c_str(), o.child_frame.c_str(), o.parent_frame.c_str(), o.child_frame.c_str(),
      o.parent_frame.c_str(), o.child_frame.c_str(), t.x(), t.y(), t.z(), rpy(0), rpy(1), rpy(2));
  return text;
}

Status CheckName(const std::string& name, const char* what) {
  bool ok = !name.empty() && name.size() <= 128;
  for (char ch : name) {
    ok = ok && ((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
                ch == '_' || ch == '/');
  }
  if (ok) return {};
  return MakeError(ErrorCode::kInvalidArgument,
                   std::string(what) + " \"" + name +
                       "\" is not a ROS name: use 1 to 128 letters, digits, '_' and '/'");
}

}  // namespace

Result<std::string> Export(const CalibrationFile& calibration, ExportFormat format,
                           const ExportOptions& options) {
  switch (format) {
    case ExportFormat::kOpenCv:
      return OpenCv(calibration);
    case ExportFormat::kRos:
      if (Status s = CheckName(options.camera_name, "the camera name"); !s) return s.error();
      return Ros(calibration, options);
    case ExportFormat::kTf:
      for (auto [name, what] : {std::pair{&options.parent_frame, "the parent frame"},
                                std::pair{&options.child_frame, "the child frame"}}) {
        if (Status s = CheckName(*name, what); !s) return s.error();
      }
      return Tf(calibration, options);
  }
  return MakeError(ErrorCode::kInvalidArgument, "unknown export format");
}

}  // namespace pthead::calib
