// The sequencer's scene runs (sequencer.h): a calibration on the scene the
// head sees, and the check of a calibration without a chart.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <future>

#include "pthead/calib/detect.h"
#include "pthead/calib/features.h"
#include "pthead/calib/scene_check.h"
#include "pthead/daemon/planner.h"
#include "pthead/daemon/sequencer.h"
#include "pthead/image/file.h"
#include "pthead/json_io.h"
#include "sequencer_parts.h"

namespace pthead::daemon {

namespace fs = std::filesystem;
using drivers::Steps;
using sequencer_parts::Encoded;
using sequencer_parts::WriteReport;

namespace {

// The largest reference image read back (a 40 MP camera's).
constexpr std::int64_t kMaxReferencePixels = 40'000'000;

// The options for features that are only matched, never refined (a
// check's, the moved-share test's): DetectFeatures keeps no image for them.
calib::FeatureOptions MatchedOnly(calib::FeatureOptions o) {
  o.refine_radius_px = 0;
  return o;
}

// Every view's features, each waited for (none outlives the run), each
// checked as a scene's view must be.
Result<std::vector<calib::ViewFeatures>> WaitForFeatures(
    std::vector<std::future<Result<calib::ViewFeatures>>>& futures, calib::ImageSize size,
    const calib::SceneOptions& options) {
  std::vector<calib::ViewFeatures> features;
  Status found;
  for (size_t k = 0; k < futures.size(); ++k) {
    auto f = futures[k].get();
    if (!found) continue;
    if (!f) {
      found = f.error().With("finding the features of view " + std::to_string(k));
      continue;
    }
    found = calib::CheckSceneFeatures(*f, static_cast<int>(k), size, options);
    features.push_back(std::move(*f));
  }
  if (!found) return found.error();
  return features;
}

// A line each for the checks of a calibration before this one (their
// verification.json): its session, and what it found.
std::vector<std::pair<std::string, std::string>> CheckHistory(
    const std::vector<nlohmann::json>& verifications) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const nlohmann::json& v : verifications) {
    std::string what = v.value("target", "chart") + ": " + v.value("verdict", "");
    if (v.contains("factor") && v["factor"].is_number()) {
      what += ", factor " + json_io::NumberText(v["factor"].get<double>());
    }
    if (v.contains("change_factor") && v["change_factor"].is_number()) {
      what += ", change factor " + json_io::NumberText(v["change_factor"].get<double>());
    }
    out.emplace_back(v.value("session", ""), what);
  }
  return out;
}

// The check's poses: each view's features matched with those found again
// in the reference's image of the same pose, where the head's return
// predicts them (the same pixel).
Result<std::vector<calib::SceneCheckPose>> MatchedWithReference(
    const calib::Session& reference, const fs::path& folder, const calib::Session& now,
    const std::vector<calib::ViewFeatures>& features, const calib::FeatureOptions& options) {
  std::vector<calib::SceneCheckPose> poses;
  for (size_t k = 0; k < now.views.size(); ++k) {
    auto image = image::ReadImage(folder / reference.views[k].image, kMaxReferencePixels);
    if (!image) return image.error().With("reading the reference's view " + std::to_string(k));
    auto seen = calib::DetectFeatures(calib::ToGrey8(*image), MatchedOnly(options));
    if (!seen) return seen.error().With("finding the reference's features");
    calib::SceneCheckPose pose{*calib::PanTiltOf(now, now.views[k]), {}, {}};
    for (const calib::FeatureMatch& m : calib::MatchFeatures(
             *seen, features[k], [](const Eigen::Vector2d& q) { return q; }, options)) {
      pose.reference.push_back(seen->points[static_cast<size_t>(m.a)]);
      pose.now.push_back(features[k].points[static_cast<size_t>(m.b)]);
    }
    poses.push_back(std::move(pose));
  }
  return poses;
}

}  // namespace

Result<std::vector<Steps>> Sequencer::SceneTargets(const SceneGrid& grid,
                                                   const Steps& start) const {
  std::vector<Steps> targets;
  for (int r = 0; r < grid.rows; ++r) {
    for (int i = 0; i < grid.cols; ++i) {
      const int c = r % 2 == 0 ? i : grid.cols - 1 - i;  // each row the other way
      auto along = [](int k, int n, double span) {
        return n > 1 ? span * (2.0 * k / (n - 1) - 1) : 0.0;
      };
      const Steps d = head_.StepsFromDegrees(along(c, grid.cols, grid.span_pan_deg),
                                             along(r, grid.rows, grid.span_tilt_deg));
      const Steps target{start.pan + d.pan, start.tilt + d.tilt};
      if (Status s = head_.CheckLimits(target); !s) {
        return s.error().With(
            "view " + std::to_string(targets.size()) + " of the scene's grid, " + "+-" +
            json_io::NumberText(grid.span_pan_deg) + " deg of pan and +-" +
            json_io::NumberText(grid.span_tilt_deg) +
            " deg of tilt around where the head is: narrow span_deg, or move the head "
            "nearer the middle of its range");
      }
      targets.push_back(target);
    }
  }
  return targets;
}

Result<std::vector<calib::ViewFeatures>> Sequencer::FramesFeatures(const Lease& lease,
                                                                   const SceneSpec& spec, int n,
                                                                   std::int64_t after_ns) {
  std::vector<calib::ViewFeatures> out;
  for (int k = 0; k < n; ++k) {
    auto frame =
        head_.FrameAfter(lease, after_ns, std::chrono::milliseconds(spec.frame_timeout_ms));
    if (!frame) return frame.error();
    after_ns = frame->exposure_start_ns + 1;
    auto f = calib::DetectFeatures(calib::ToGrey8(frame->image), MatchedOnly(spec.scene.features));
    if (!f) return f.error();
    out.push_back(std::move(*f));
  }
  return out;
}

Result<double> Sequencer::MovedShare(const Lease& lease, const SceneSpec& spec,
                                     const std::vector<calib::ViewFeatures>& before,
                                     StageCounter& stages) {
  const std::string checking = "checking that the scene stood still";
  if (Status s = stages.Next(checking); !s) return s.error();
  if (auto back = head_.AwaitStopped(lease); !back) return back.error().With(checking);
  if (Status s = stages.Sleep(spec.settle_ms, checking); !s) return s.error();
  auto after = FramesFeatures(lease, spec, 1, drivers::MonotonicNowNs());
  if (!after) return after.error().With(checking);
  const calib::FeatureOptions& o = spec.scene.features;
  const double baseline = calib::StillShare(before[0], before[1], o);
  const double again = calib::StillShare(before[0], (*after)[0], o);
  const double moved = baseline > 0 ? std::max(0.0, 1 - again / baseline) : 0.0;
  if (moved > spec.max_moved_share) {
    char text[320];
    std::snprintf(text, sizeof text,
                  "%.0f%% of the features seen at the start before the run were gone from "
                  "where they were at the return, and at most %.0f%% may be: is something in "
                  "the scene moving? Calibrate on a static scene",
                  100 * moved, 100 * spec.max_moved_share);
    return MakeError(ErrorCode::kDegenerate, text);
  }
  return moved;
}

calib::CalibrationFile Sequencer::SceneCalibration(const Lease& lease, const SceneSpec& spec,
                                                   const calib::SceneCalibration& scene,
                                                   const std::vector<calib::PanTilt>& angles) {
  calib::CalibrationFile c;
  calib::Solution solution = calib::SolutionOfScene(scene, angles);
  c.lens = LensNow(lease, &solution.report.warnings);
  c.created = pthead::NowIso8601();
  c.frames_per_view = spec.frames_per_view;
  c.target = calib::CalibrationFile::Target::kScene;
  c.scene = calib::ToJson(scene);
  c.scene["grid"] = {spec.grid.cols, spec.grid.rows};
  c.scene["span_deg"] = {spec.grid.span_pan_deg, spec.grid.span_tilt_deg};
  c.solution = std::move(solution);
  return c;
}

Result<fs::path> Sequencer::SaveSceneReference(const calib::Session& session,
                                               const std::vector<std::string>& pngs,
                                               const std::vector<calib::ViewFeatures>& features,
                                               const std::string& created,
                                               const Steps& start) const {
  const SceneGrid& grid = kSceneReferenceGrid;
  std::vector<size_t> chosen;
  for (const double tilt : {-grid.span_tilt_deg, grid.span_tilt_deg}) {
    for (const double pan : {-grid.span_pan_deg, grid.span_pan_deg}) {
      const Steps d = head_.StepsFromDegrees(pan, tilt);
      auto off = [&](const calib::SessionView& v) {
        return std::hypot(static_cast<double>(v.pan_steps - start.pan - d.pan),
                          static_cast<double>(v.tilt_steps - start.tilt - d.tilt));
      };
      size_t best = 0;
      for (size_t k = 1; k < session.views.size(); ++k) {
        if (off(session.views[k]) < off(session.views[best])) best = k;
      }
      if (std::find(chosen.begin(), chosen.end(), best) == chosen.end()) chosen.push_back(best);
    }
  }
  calib::Session reference = session;
  reference.views.clear();
  std::vector<std::string> images;
  nlohmann::json counts = nlohmann::json::array();
  for (const size_t k : chosen) {
    reference.views.push_back(session.views[k]);
    images.push_back(pngs.at(k));
    counts.push_back(features.at(k).points.size());
  }
  const nlohmann::json document = {{"verdict", "reference"},
                                   {"target", "scene"},
                                   {"calibration", created},
                                   {"features", counts},
                                   {"warnings", nlohmann::json::array()},
                                   {"from", "the calibration's own views"}};
  return store_.SaveSession(reference, images, {{"verification.json", document.dump(2) + "\n"}});
}

Result<SequenceResult> Sequencer::RunScene(const Lease& lease, const SceneSpec& spec,
                                           const OnProgress& progress,
                                           const std::atomic<bool>& cancel,
                                           const std::atomic<bool>& stay) {
  const auto t0 = std::chrono::steady_clock::now();
  auto start = head_.Position(lease);
  if (!start) return start.error().With("reading the start position");
  auto targets = SceneTargets(spec.grid, *start);
  if (!targets) return targets.error();
  const int views = static_cast<int>(targets->size());
  StageCounter stages(progress, VerifyStages(views) + 1, cancel);
  Captured captured;
  captured.session.target = calib::Session::Target::kScene;
  const calib::Session& session = captured.session;
  Returner returner(head_, lease, *start, stay);
  // The start as it is before the run, to tell a moving scene by at the return.
  auto before = FramesFeatures(lease, spec, 2, head_.LastMotionEndNs());
  if (!before) return before.error().With("looking at the scene before the run");
  const Shots shots{*targets, spec, 0, spec.scene.features};
  const std::string solving = "finding the scene's features and solving";
  if (Status s = CaptureViews(lease, *start, shots, stages, solving, returner, captured); !s) {
    for (auto& f : captured.features) f.wait();
    return returner.Fail(s.error());
  }
  auto features = WaitForFeatures(captured.features, session.image_size, spec.scene);
  if (!features) return returner.Fail(features.error());
  std::vector<calib::PanTilt> angles;
  for (const calib::SessionView& v : session.views) angles.push_back(*calib::PanTiltOf(session, v));
  calib::SceneOptions options = spec.scene;
  if (spec.principal_at_centre) {
    options.solve.start.u0 = session.image_size.width / 2.0;
    options.solve.start.v0 = session.image_size.height / 2.0;
  }
  captured.session.scene_start =
      calib::Session::SceneStart{options.solve.start,
                                 options.solve.camera_from_robot,
                                 options.solve.offset_m,
                                 spec.offset_from,
                                 calib::RadToDeg(options.solve.encoder_sigma_rad),
                                 options.solve.kinematics};
  auto scene = calib::CalibrateScene(*features, angles, session.image_size, options);
  if (!scene) return returner.Fail(scene.error());
  calib::DropImages(*features);  // refined and solved: only the points are needed now
  scene->offset_from = spec.offset_from;
  auto moved = MovedShare(lease, spec, *before, stages);
  if (!moved) return returner.Fail(moved.error());
  if (Status s = stages.Next("saving the session"); !s) return returner.Fail(s.error());
  auto pngs = Encoded(captured.pngs);
  if (!pngs) return returner.Fail(pngs.error());
  SequenceResult out;
  out.minimum_seconds = SceneRunSeconds(head_, *start, *targets, spec.settle_ms / 1000.0,
                                        spec.frames_per_view, spec.approach_deg);
  out.calibration = SceneCalibration(lease, spec, *scene, angles);
  out.calibration.scene["moved_share"] = *moved;
  out.calibration.image_size = session.image_size;
  out.calibration.quality = calib::ToJson(
      calib::AssessQuality(out.calibration.solution, session.image_size, spec.quality));
  std::vector<std::vector<Eigen::Vector2d>> points;
  for (const calib::ViewFeatures& f : *features) points.push_back(f.points);
  // Its checks' first reference, so that the first check already checks.
  auto reference = SaveSceneReference(session, *pngs, *features, out.calibration.created, *start);
  if (!reference) return returner.Fail(reference.error().With("saving the scene's reference"));
  out.calibration.scene["reference"] = fs::relative(*reference, store_.dir()).string();
  if (Status s = sequencer_parts::SaveCalibrationSession(
          store_, session, *pngs,
          [&](const calib::CalibrationFile& c) {
            return report::SceneCalibrationReport(c, angles, points, captured.images);
          },
          out);
      !s) {
    return returner.Fail(s.error());
  }
  return MakeCurrent(returner, stages, t0, std::move(out));
}

Result<std::vector<Steps>> Sequencer::SceneVerifyTargets(const SceneVerifySpec& spec,
                                                         const Steps& start,
                                                         std::optional<calib::Session>* reference) {
  if (spec.reference.empty()) return SceneTargets(spec.grid, start);
  auto read = calib::ReadSession(spec.reference / "session.json");
  if (!read) return read.error().With("reading the scene's reference");
  std::vector<Steps> targets;
  for (const calib::SessionView& v : read->views) {
    const Steps target{v.pan_steps, v.tilt_steps};
    if (Status s = head_.CheckLimits(target); !s) {
      return s.error().With("the reference's view " + std::to_string(targets.size()) +
                            ": the limits changed since it was recorded; record a new one "
                            "with verify {\"target\": \"scene\", \"reference\": true}");
    }
    targets.push_back(target);
  }
  *reference = std::move(*read);
  return targets;
}

Result<SceneVerifyResult> Sequencer::VerifyScene(const Lease& lease, const SceneVerifySpec& spec,
                                                 const calib::CalibrationFile& calibration,
                                                 const OnProgress& progress,
                                                 const std::atomic<bool>& cancel,
                                                 const std::atomic<bool>& stay) {
  const auto t0 = std::chrono::steady_clock::now();
  auto start = head_.Position(lease);
  if (!start) return start.error().With("reading the start position");
  std::optional<calib::Session> reference;
  auto targets = SceneVerifyTargets(spec, *start, &reference);
  if (!targets) return targets.error();
  StageCounter stages(progress, VerifyStages(static_cast<int>(targets->size())), cancel);
  Captured captured;
  captured.session.target = calib::Session::Target::kScene;
  const calib::Session& session = captured.session;
  Returner returner(head_, lease, *start, stay);
  const Shots shots{*targets, spec, 0, MatchedOnly(spec.scene.features)};
  const std::string then =
      reference ? "comparing the scene with its reference" : "finding the scene's features";
  if (Status s = CaptureViews(lease, *start, shots, stages, then, returner, captured); !s) {
    for (auto& f : captured.features) f.wait();
    return returner.Fail(s.error());
  }
  auto features = WaitForFeatures(captured.features, session.image_size, spec.scene);
  if (!features) return returner.Fail(features.error());
  if (session.image_size.width != calibration.image_size.width ||
      session.image_size.height != calibration.image_size.height) {
    return returner.Fail(MakeError(ErrorCode::kInvalidArgument,
                                   "the camera delivers images of another size than the "
                                   "calibration's: calibrate again"));
  }
  SceneVerifyResult out;
  for (const calib::ViewFeatures& f : *features) {
    out.features.push_back(static_cast<int>(f.points.size()));
  }
  nlohmann::json document = {{"verdict", "reference"}};
  std::vector<calib::SceneCheckPose> poses;
  if (reference) {
    auto matched =
        MatchedWithReference(*reference, spec.reference, session, *features, spec.scene.features);
    if (!matched) return returner.Fail(matched.error());
    poses = std::move(*matched);
    auto check = calib::CheckScene(calibration.solution.calibration, poses, spec.check);
    if (!check) return returner.Fail(check.error());
    out.check = *check;
    document = calib::ToJson(*check);
    document["reference"] = fs::relative(spec.reference, store_.dir()).string();
  }
  if (Status s = stages.Next("saving the session"); !s) return returner.Fail(s.error());
  out.warnings = LensWarnings(calibration.lens, head_.Lens(lease));
  document["target"] = "scene";
  document["calibration"] = calibration.created;
  document["features"] = out.features;
  document["warnings"] = out.warnings;
  const calib::Calibration& c = calibration.solution.calibration;
  captured.session.scene_start =
      calib::Session::SceneStart{c.intrinsics,
                                 c.camera_from_robot,
                                 c.camera_from_robot.t.norm(),
                                 "the calibration of " + calibration.created,
                                 head_.Resolution().pan_deg,
                                 c.kinematics};
  auto pngs = Encoded(captured.pngs);
  if (!pngs) return returner.Fail(pngs.error());
  const auto history = CheckHistory(store_.VerificationsOf(calibration.created));
  auto folder = store_.SaveSession(
      session, *pngs, {{"verification.json", document.dump(2) + "\n"}},
      [&](const fs::path& partial, const fs::path& named) {
        if (!out.check) return;  // a reference has no report
        out.report = WriteReport(
            report::SceneCheckReport(*out.check, calibration, poses, captured.images, history),
            partial, named);
      });
  if (!folder) return returner.Fail(folder.error());
  out.session = *folder;
  stages.Report("returning to the start");
  if (Status s = returner.Arrived(); !s) return returner.Fail(s.error());
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace pthead::daemon
