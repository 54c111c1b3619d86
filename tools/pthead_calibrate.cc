// pthead-calibrate: the offline solver. Reads a capture session, solves the
// calibration, writes calibration.json and prints a summary; verifies a
// calibration on another session's views; compares two calibrations;
// exports a calibration to other stacks' formats; or detects a chessboard in
// one image.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "calibration_text.h"
#include "cli_checks.h"
#include "comparison_text.h"
#include "images_module.h"
#include "pthead/calib/compare.h"
#include "pthead/calib/exports.h"
#include "pthead/calib/files.h"
#include "pthead/calib/quality.h"
#include "pthead/calib/scene_result.h"
#include "pthead/calib/verify.h"
#include "pthead/version.h"
#include "verification_text.h"

namespace fs = std::filesystem;
using namespace pthead;

namespace {

constexpr int kExitError = 1;  // the input or the solve failed
constexpr int kExitUsage = 2;  // bad command line

int Fail(const std::string& message) {
  std::cerr << "pthead-calibrate: " << message << "\n";
  return kExitError;
}

// A value on the command line that cannot be used: exit 2, as CLI11's own.
int Usage(const std::string& message) {
  std::cerr << "pthead-calibrate: " << message << "\nRun with --help for more information.\n";
  return kExitUsage;
}

// What was solved, then the calibration as ptheadctl prints it.
void PrintSummary(const calib::CalibrationFile& file, size_t views, size_t points,
                  const std::string& out) {
  const calib::Solution& s = file.solution;
  std::printf("solved %zu views, %zu points: method %s, model %s, %.3f s\n", views, points,
              std::string(calib::ToString(s.method)).c_str(),
              std::string(calib::ToString(s.model)).c_str(), s.report.solve_time_s);
  std::printf("%s: %d %s, %s", std::string(calib::ToString(s.method)).c_str(), s.report.iterations,
              s.method == calib::Method::kEa ? "generations" : "iterations",
              s.report.termination.c_str());
  // A scene's solve starts from the nominal intrinsics, not an estimate.
  if (file.target == calib::CalibrationFile::Target::kChart) {
    std::printf("; initial estimate %.3f px", s.report.initial_rms_px);
  }
  std::printf("\n");
  tools::PrintCalibrationBody(nlohmann::json::parse(calib::CalibrationToJson(file)));
  std::printf("wrote %s\n", out.c_str());
}

// Finds a view's chart in its image with the images module, which is loaded
// (once) by the first view of an image: never for a session of points.
Result<std::vector<Eigen::Vector2d>> FindChart(const fs::path& image, const calib::Session& session,
                                               std::int64_t max_image_pixels) {
  auto module = tools::LoadImagesModule();
  if (!module) return module.error();
  return (*module)->find_chart(image, session, max_image_pixels);
}

// Says where the report was written; false (having said why) when it was not.
bool SayReport(const Result<fs::path>& index) {
  if (!index) {
    std::cerr << "pthead-calibrate: the report was not written: " << index.error().message << "\n";
    return false;
  }
  std::cout << "report: " << index->string() << "\n";
  return true;
}

struct SolveArgs {
  std::string dir, output, report, method = "lm", model = "pinhole";
  std::string kinematics;  // empty: the solver's default
  std::uint64_t seed = 1;
  calib::PosePrior pose_prior;
  std::int64_t max_image_pixels = calib::kMaxImagePixels;
};

// A scene's session (session.json `target` scene): solved on its images
// from its scene.start, as the daemon did (docs/calibration.md,
// "Calibrating on the scene"), into calibration.json with `target` scene.
int SolveScene(const SolveArgs& args, const calib::Session& session, const fs::path& folder) {
  if (args.method != "lm" || args.model != "pinhole" || !args.kinematics.empty() ||
      !args.report.empty()) {
    return Usage(
        "a scene's session is solved with the pinhole model by Levenberg-Marquardt, the "
        "kinematics its scene.start names and no report: drop --method, --model, --kinematics "
        "and --report");
  }
  auto module = tools::LoadImagesModule();
  if (!module) return Fail(module.error().message);
  auto scene = (*module)->calibrate_scene(session, folder, args.max_image_pixels);
  if (!scene) return Fail((folder / "session.json").string() + ": " + scene.error().message);
  const fs::path out = args.output.empty() ? folder / "calibration.json" : fs::path(args.output);
  calib::CalibrationFile file{pthead::NowIso8601(), session.image_size,
                              calib::SolutionOfScene(*scene, calib::SceneAngles(session)),
                              fs::absolute(folder).lexically_normal().string()};
  file.frames_per_view = 1;  // the views' saved images, one frame each
  file.target = calib::CalibrationFile::Target::kScene;
  file.scene = calib::ToJson(*scene);
  file.quality = calib::ToJson(calib::AssessQuality(file.solution, session.image_size, {}));
  if (auto st = calib::WriteCalibration(file, out); !st) return Fail(st.error().message);
  PrintSummary(file, session.views.size(), static_cast<size_t>(scene->solution.points),
               out.string());
  return 0;
}

int Solve(const SolveArgs& args) {
  calib::SolveOptions options;
  options.pose_prior = args.pose_prior;
  auto m = calib::ParseMethod(args.method);
  if (!m) return Usage("unknown --method '" + args.method + "' (use " + calib::MethodNames() + ")");
  auto cm = calib::ParseCameraModel(args.model);
  if (!cm) {
    return Usage("unknown --model '" + args.model + "' (use " + calib::CameraModelNames() + ")");
  }
  if (!args.kinematics.empty()) {
    auto k = calib::ParseKinematicsModel(args.kinematics);
    if (!k)
      return Usage("unknown --kinematics '" + args.kinematics + "' (use " +
                   calib::KinematicsModelNames() + ")");
    options.kinematics = *k;
  }
  options.method = *m;
  options.model = *cm;
  options.ea.seed = args.seed;
  if (Status valid = options.Validate(); !valid) return Usage(valid.error().message);
  const fs::path folder(args.dir);
  if (!fs::is_directory(folder)) return Fail(args.dir + ": not a session folder");
  auto session = calib::ReadSession(folder / "session.json");
  if (!session) return Fail(session.error().message);
  if (session->target == calib::Session::Target::kScene) return SolveScene(args, *session, folder);
  auto problem = calib::BuildProblem(*session, folder, FindChart, args.max_image_pixels);
  if (!problem) return Fail((folder / "session.json").string() + ": " + problem.error().message);
  auto solution = calib::Solve(*problem, options);
  if (!solution) return Fail("the calibration failed: " + solution.error().message);
  const fs::path out = args.output.empty() ? folder / "calibration.json" : fs::path(args.output);
  // The session by its absolute path: the file may be moved (into a
  // daemon's state folder, whose reader refuses a relative path that climbs).
  calib::CalibrationFile file{pthead::NowIso8601(), session->image_size, *solution,
                              fs::absolute(folder).lexically_normal().string()};
  // The session's points average its frames; a view detected here from
  // its image has one frame's noise.
  const bool all_points =
      std::all_of(session->views.begin(), session->views.end(),
                  [](const calib::SessionView& v) { return !v.points.empty(); });
  file.frames_per_view = all_points ? session->frames_per_view : 1;
  // The verdict with the default range and thresholds (docs/calibration.md).
  file.quality = calib::ToJson(calib::AssessQuality(*solution, session->image_size, {}));
  if (auto st = calib::WriteCalibration(file, out); !st) return Fail(st.error().message);
  size_t points = 0;
  for (const auto& v : problem->views) points += v.world.size();
  PrintSummary(file, problem->views.size(), points, out.string());
  if (!args.report.empty()) {
    auto module = tools::LoadImagesModule();
    if (!module) return Fail("the report was not written: " + module.error().message);
    if (!SayReport((*module)->calibration_report(file, *problem, *session, folder, args.report))) {
      return kExitError;
    }
  }
  return 0;
}

struct ExportArgs {
  std::string calibration, format, output;
  calib::ExportOptions names;
};

int ExportTo(const ExportArgs& args) {
  auto format = calib::ParseExportFormat(args.format);
  if (!format) {
    return Usage("unknown --format '" + args.format + "' (use " + calib::ExportFormatNames() + ")");
  }
  auto file = calib::ReadCalibration(args.calibration);
  if (!file) return Fail(file.error().message);
  auto text = calib::Export(*file, *format, args.names);
  if (!text) return Usage(text.error().message);
  if (args.output.empty()) {
    std::cout << *text;
    return 0;
  }
  if (auto st = pthead::WriteFileAtomically(args.output, *text); !st)
    return Fail(st.error().message);
  std::cout << "wrote " << args.output << " (" << calib::ToString(*format) << ")\n";
  return 0;
}

struct VerifyArgs {
  std::string calibration, dir, report;
  double tolerance = calib::kDefaultVerifyTolerance;
  bool json = false;
};

int Verify(const VerifyArgs& args, std::int64_t max_image_pixels) {
  auto file = calib::ReadCalibration(args.calibration);
  if (!file) return Fail(file.error().message);
  const fs::path folder(args.dir);
  if (!fs::is_directory(folder)) return Fail(args.dir + ": not a session folder");
  auto session = calib::ReadSession(folder / "session.json");
  if (!session) return Fail(session.error().message);
  auto problem = calib::BuildProblem(*session, folder, FindChart, max_image_pixels);
  if (!problem) return Fail((folder / "session.json").string() + ": " + problem.error().message);
  std::vector<calib::VerifyView> views;
  for (size_t k = 0; k < problem->views.size(); ++k) {
    const calib::View& v = problem->views[k];
    if (!v.pan_tilt) {
      return Fail((folder / "session.json").string() + ": view " + std::to_string(k) +
                  " has no pan and tilt (a general robot pose): only a pan-tilt head's views "
                  "can be predicted");
    }
    views.push_back({*v.pan_tilt, v.world, v.image});
  }
  const calib::Solution& s = file->solution;
  auto verification =
      calib::Verify(calib::PointingModelOf(s), s.report.image_sigma_px, views, args.tolerance);
  if (!verification) return Fail(verification.error().message);
  nlohmann::json out = calib::ToJson(*verification);
  out["calibration"] = file->created;
  for (size_t k = 0; k < out["views"].size(); ++k) {
    out["views"][k]["image"] = session->views[k].image;
  }
  if (args.json) {
    std::cout << out.dump() << "\n";
  } else {
    tools::PrintVerification(out);
  }
  if (!args.report.empty()) {
    auto module = tools::LoadImagesModule();
    if (!module) return Fail("the report was not written: " + module.error().message);
    if (!SayReport((*module)->verification_report(*verification, *file, views, *session, folder,
                                                  args.report))) {
      return kExitError;
    }
  }
  return tools::VerdictExit(out);
}

struct CompareArgs {
  std::string a, b;
  double range_m = 0;  // 0: the first calibration's quality.range_m
  double max_factor = calib::CompareOptions{}.max_factor;
  bool json = false;
};

int Compare(const CompareArgs& args) {
  auto a = calib::ReadCalibration(args.a);
  if (!a) return Fail(a.error().message);
  auto b = calib::ReadCalibration(args.b);
  if (!b) return Fail(b.error().message);
  calib::CompareOptions options = calib::CompareOptionsOf(*a);
  if (args.range_m > 0) options.range_m = args.range_m;
  options.max_factor = args.max_factor;
  auto comparison = calib::CompareCalibrations(*a, *b, options);
  if (!comparison) return Fail(comparison.error().message);
  const nlohmann::json out = calib::ToJson(*comparison);
  if (args.json) {
    std::cout << out.dump() << "\n";
  } else {
    tools::PrintComparison(out, args.a, args.b);
  }
  return tools::ComparisonExit(out);
}

void AddCompareOptions(CLI::App* cmd, CompareArgs* args) {
  cmd->add_option("A", args->a, "The first calibration.json")->required();
  cmd->add_option("B", args->b, "The second calibration.json, of the same head and camera")
      ->required();
  cmd->add_option("--range", args->range_m,
                  "Metres from the camera at which projections are compared (default: the "
                  "first calibration's quality.range_m, else 5)")
      ->check(tools::Within(1e-3, 1e6));
  cmd->add_option("--max-factor", args->max_factor,
                  "The largest factor (the difference against its prediction) still consistent")
      ->capture_default_str()
      ->check(tools::Within(1, 100));
  cmd->add_flag("--json", args->json, "Print the comparison as JSON");
}

// "chessboard:9x6" -> 9, 6.
bool ParseChessboard(const std::string& text, int* cols, int* rows) {
  const std::string prefix = "chessboard:";
  if (text.rfind(prefix, 0) != 0) return false;
  const std::string dims = text.substr(prefix.size());
  const size_t x = dims.find('x');
  if (x == std::string::npos || x == 0 || x + 1 == dims.size()) return false;
  auto digits = [](const std::string& d) {
    return d.size() <= 4 &&
           std::all_of(d.begin(), d.end(), [](char c) { return c >= '0' && c <= '9'; });
  };
  const std::string a = dims.substr(0, x), b = dims.substr(x + 1);
  if (!digits(a) || !digits(b)) return false;
  *cols = std::stoi(a);
  *rows = std::stoi(b);
  return true;
}

int Detect(const std::string& image_path, const std::string& chart, std::int64_t max_pixels) {
  int cols = 0, rows = 0;
  if (!ParseChessboard(chart, &cols, &rows)) {
    return Usage(
        "--chart must be chessboard:COLSxROWS (inner corners), for example chessboard:9x6");
  }
  if (!fs::exists(image_path)) return Fail(image_path + ": no such file");
  auto module = tools::LoadImagesModule();
  if (!module) return Fail(module.error().message);
  auto out = (*module)->detect(image_path, cols, rows, max_pixels);
  if (!out) return Fail(out.error().message);
  std::cout << out->dump() << "\n";
  return 0;
}

// The solve command's arguments and options, into *args.
void AddSolveOptions(CLI::App* cmd, SolveArgs* args) {
  cmd->add_option("SESSION_DIR", args->dir, "Capture session folder (holds session.json)")
      ->required();
  cmd->add_option("-o,--output", args->output, "Result file (default SESSION_DIR/calibration.json)")
      ->check(tools::kNonEmpty);
  cmd->add_option("--report", args->report,
                  "Also write the report (index.html, annotated views, charts) into this folder")
      ->check(tools::kNonEmpty);
  cmd->add_option("--method", args->method, "Refinement: lm (default), ea or closed-form")
      ->capture_default_str();
  cmd->add_option("--model", args->model, "Camera model: " + calib::CameraModelNames())
      ->capture_default_str();
  cmd->add_option("--kinematics", args->kinematics,
                  "Pan-tilt kinematics: ideal (the paper's; default, with a warning where the "
                  "views say otherwise) or axes (the tilt axis' skew and offset estimated)");
  cmd->add_option("--seed", args->seed, "Seed of the evolutionary algorithm")
      ->capture_default_str()
      ->check(tools::kInteger);
  cmd->add_option("--pose-prior-deg", args->pose_prior.rotation_deg,
                  "One-sigma rotation error of general (base_from_robot) poses")
      ->capture_default_str()
      ->check(tools::kPositive);
  cmd->add_option("--pose-prior-m", args->pose_prior.translation_m,
                  "One-sigma translation error of general (base_from_robot) poses")
      ->capture_default_str()
      ->check(tools::kPositive);
}

// The export command's arguments and options, into *args.
void AddExportOptions(CLI::App* cmd, ExportArgs* args) {
  cmd->add_option("CALIBRATION", args->calibration, "calibration.json")->required();
  cmd->add_option("--format", args->format,
                  "opencv (cv::FileStorage YAML), ros (camera_info YAML) or tf "
                  "(static_transform_publisher and a URDF joint)")
      ->required();
  cmd->add_option("-o,--output", args->output, "File to write (default: standard output)")
      ->check(tools::kNonEmpty);
  cmd->add_option("--camera-name", args->names.camera_name, "ros: camera_name")
      ->capture_default_str()
      ->check(tools::kNonEmpty);
  cmd->add_option("--parent-frame", args->names.parent_frame, "tf: the robot frame's name")
      ->capture_default_str()
      ->check(tools::kNonEmpty);
  cmd->add_option("--child-frame", args->names.child_frame, "tf: the camera optical frame's name")
      ->capture_default_str()
      ->check(tools::kNonEmpty);
}

// The verify command's arguments and options, into *args.
void AddVerifyOptions(CLI::App* cmd, VerifyArgs* args) {
  cmd->add_option("CALIBRATION", args->calibration, "calibration.json")->required();
  cmd->add_option("SESSION_DIR", args->dir,
                  "Capture session folder of views the calibration was not solved from")
      ->required();
  cmd->add_option("--tolerance", args->tolerance,
                  "The largest factor (the error against its expectation) that is still ok")
      ->capture_default_str()
      ->check(tools::Within(1, 100));
  cmd->add_flag("--json", args->json, "Print the verification as JSON");
  cmd->add_option("--report", args->report,
                  "Also write the report (index.html, annotated views, charts) into this folder")
      ->check(tools::kNonEmpty);
}

int Run(int argc, char** argv) {
  CLI::App app{
      "pthead-calibrate: solves a pan-tilt camera calibration offline (Yang and "
      "Illingworth, BMVC 1994)",
      "pthead-calibrate"};
  app.set_version_flag("--version", std::string("pthead-calibrate ") + kVersion);
  app.allow_extras();  // an unknown command is named after the parse (CommandProblem)

  SolveArgs sa;
  auto* solve = app.add_subcommand("solve", "Solve SESSION_DIR/session.json and write the result");
  AddSolveOptions(solve, &sa);
  ExportArgs ea;
  auto* exporter = app.add_subcommand(
      "export", "Write a calibration in a format other stacks read: opencv, ros or tf");
  AddExportOptions(exporter, &ea);
  VerifyArgs va;
  auto* verify = app.add_subcommand(
      "verify",
      "Predict a session's views from a calibration and compare (exit 4 when worse than "
      "expected)");
  AddVerifyOptions(verify, &va);
  CompareArgs ca;
  auto* compare = app.add_subcommand(
      "compare",
      "Compare two calibrations of one head against the difference their sigmas predict (exit "
      "4 when inconsistent)");
  AddCompareOptions(compare, &ca);
  std::string image, chart;
  auto* detect = app.add_subcommand("detect", "Find a chessboard in an image; print JSON");
  detect->add_option("IMAGE", image, "Image file: PNG, JPEG or binary PNM")->required();
  detect->add_option("--chart", chart, "chessboard:COLSxROWS, the inner corners")->required();
  for (CLI::App* sub : {solve, verify, detect}) {
    sub->add_option("--max-image-pixels", sa.max_image_pixels,
                    "Refuse an image whose header claims more pixels than this")
        ->capture_default_str()
        ->check(tools::kInteger & CLI::Range(std::int64_t{1}, std::int64_t{1} << 31));
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitUsage;
  }
  if (const std::string problem = tools::CommandProblem(app); !problem.empty()) {
    return Usage(problem);
  }
  if (*solve) return Solve(sa);
  if (*exporter) return ExportTo(ea);
  if (*verify) return Verify(va, sa.max_image_pixels);
  if (*compare) return Compare(ca);
  return Detect(image, chart, sa.max_image_pixels);
}

}  // namespace

int main(int argc, char** argv) {
  return pthead::tools::RunGuarded("pthead-calibrate", Run, argc, argv);
}
