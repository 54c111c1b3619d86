// The command-line tools, run as a user runs them.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include "pthead/harness/daemon.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;

using pthead::test::Outcome;
using pthead::test::Sh;

std::string Bin(const std::string& tool) { return std::string(PTHEAD_BIN_DIR) + "/" + tool; }

std::string Config() { return std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json"; }

class Cli : public pthead::test::TempDirTest {
 protected:
  // What an export must never write over, made in dir_/nodes: a FIFO, a
  // symlink to a folder and (as root) a character device like /dev/null.
  std::vector<fs::path> Nodes() {
    const fs::path d = dir_ / "nodes";
    fs::create_directories(d / "folder");
    std::vector<fs::path> nodes = {d / "fifo", d / "link"};
    EXPECT_EQ(::mkfifo(nodes[0].c_str(), 0644), 0);
    fs::create_directory_symlink(d / "folder", nodes[1]);
    if (::mknod((d / "mynull").c_str(), S_IFCHR | 0666, makedev(1, 3)) == 0) {
      nodes.push_back(d / "mynull");
    }
    return nodes;
  }
  // `command` with -o NODE for each node: refused, exit 1, the node kept.
  void ExpectEachNodeRefused(const std::string& command) {
    for (const fs::path& node : Nodes()) {
      const Outcome r = Sh("timeout 20 " + command + " -o " + node.string());
      EXPECT_EQ(r.code, 1) << command << " -o " << node << ": " << r.out;
      EXPECT_NE(r.out.find(node.string() + ": it is a"), std::string::npos) << r.out;
      EXPECT_NE(r.out.find("not a regular file"), std::string::npos) << r.out;
      EXPECT_EQ(r.out.find("wrote"), std::string::npos) << r.out;
      EXPECT_FALSE(fs::is_regular_file(fs::symlink_status(node))) << node;
    }
    fs::remove_all(dir_ / "nodes");
  }
};

TEST_F(Cli, EveryToolAnswersHelpAndVersionAndRejectsBadArguments) {
  for (const char* tool :
       {"ptheadd", "ptheadctl", "pthead-calibrate", "pthead-synth", "pthead-sim-ptu"}) {
    const Outcome help = Sh(Bin(tool) + " --help");
    EXPECT_EQ(help.code, 0) << tool;
    EXPECT_NE(help.out.find(tool), std::string::npos) << help.out;
    const Outcome version = Sh(Bin(tool) + " --version");
    EXPECT_EQ(version.code, 0) << tool;
    EXPECT_NE(version.out.find("0.1.0"), std::string::npos) << version.out;
    const Outcome bad = Sh(Bin(tool) + " --no-such-option");
    EXPECT_EQ(bad.code, 2) << tool << ": " << bad.out;
  }
}

TEST_F(Cli, SynthRefusesNumbersThatAreNot) {
  for (const char* bad : {"--motion-deg nan", "--motion-deg inf", "--pan0 1e400", "--step-deg nan",
                          "--tilt-step-deg -1"}) {
    const Outcome r = Sh(Bin("pthead-synth") + " --config " + Config() + " --out " +
                         (dir_ / "s").string() + " " + bad);
    EXPECT_EQ(r.code, 2) << bad << ": " << r.out;
    EXPECT_FALSE(fs::exists(dir_ / "s")) << bad;
  }
}

TEST_F(Cli, SynthThenSolveRecoversTheGroundTruth) {
  const fs::path s = dir_ / "session";
  const Outcome synth = Sh(Bin("pthead-synth") + " --config " + Config() + " --out " + s.string());
  ASSERT_EQ(synth.code, 0) << synth.out;
  const Outcome solve =
      Sh(Bin("pthead-calibrate") + " solve " + s.string() + " --report " + (s / "report").string());
  ASSERT_EQ(solve.code, 0) << solve.out;
  EXPECT_NE(solve.out.find("rms:          "), std::string::npos);
  EXPECT_NE(solve.out.find("report: " + (s / "report" / "index.html").string()), std::string::npos)
      << solve.out;
  for (const char* file : {"index.html", "view-0.png", "view-1.png", "view-2.png", "rms.svg"}) {
    EXPECT_TRUE(fs::exists(s / "report" / file)) << file;
  }
  // A report folder that cannot be made is exit 1, with the reason.
  std::ofstream(dir_ / "afile") << "x";
  const Outcome unwritable =
      Sh(Bin("pthead-calibrate") + " solve " + s.string() + " --output " +
         (dir_ / "c.json").string() + " --report " + (dir_ / "afile" / "report").string());
  EXPECT_EQ(unwritable.code, 1) << unwritable.out;
  EXPECT_NE(unwritable.out.find("the report was not written: cannot create"), std::string::npos)
      << unwritable.out;
  std::ifstream in(s / "calibration.json");
  const auto result = nlohmann::json::parse(in);
  EXPECT_EQ(result["format"], "pthead-calibration/1");
  EXPECT_EQ(result["method"], "lm");
  const double ku = result["intrinsics"]["ku"], sku = result["stddev"]["ku"];
  EXPECT_LT(std::abs(ku - 1400.0), 4 * sku) << ku << " +- " << sku;
  const double tz = result["camera_from_robot"]["t"][2];
  const double stz = result["stddev"]["camera_from_robot"]["translation_m"][2];
  EXPECT_LT(std::abs(tz - -0.03), 4 * stz) << tz << " +- " << stz;
  EXPECT_LT(result["rms_px"].get<double>(), 0.1);

  const Outcome ea = Sh(Bin("pthead-calibrate") + " solve " + s.string() +
                        " --method ea --output " + (dir_ / "ea.json").string());
  ASSERT_EQ(ea.code, 0) << ea.out;
  EXPECT_TRUE(fs::exists(dir_ / "ea.json"));

  // Exports (read back by their own libraries in Exports.*): to standard
  // output, or to a file.
  const std::string exporter =
      Bin("pthead-calibrate") + " export " + (s / "calibration.json").string();
  Outcome out = Sh(exporter + " --format ros --camera-name head");
  EXPECT_EQ(out.code, 0) << out.out;
  EXPECT_NE(out.out.find("camera_name: head"), std::string::npos) << out.out;
  EXPECT_NE(out.out.find("distortion_model: plumb_bob"), std::string::npos) << out.out;
  out = Sh(exporter + " --format opencv -o " + (dir_ / "cv.yaml").string());
  EXPECT_EQ(out.code, 0) << out.out;
  EXPECT_EQ(out.out, "wrote " + (dir_ / "cv.yaml").string() + " (opencv)\n");
  std::ifstream cv(dir_ / "cv.yaml");
  const std::string cv_text((std::istreambuf_iterator<char>(cv)), {});
  EXPECT_EQ(cv_text.rfind("%YAML:1.0", 0), 0u) << cv_text;
  ExpectEachNodeRefused(exporter + " --format ros");
  out = Sh(exporter + " --format tf --parent-frame tilt --child-frame cam");
  EXPECT_EQ(out.code, 0) << out.out;
  EXPECT_NE(out.out.find(" tilt cam\n"), std::string::npos) << out.out;
  out = Sh(exporter + " --format png");
  EXPECT_EQ(out.code, 2) << out.out;
  EXPECT_NE(out.out.find("use \"opencv\", \"ros\" or \"tf\""), std::string::npos) << out.out;
  out = Sh(exporter + " --format tf --child-frame 'a b'");
  EXPECT_EQ(out.code, 2) << out.out;
  out = Sh(Bin("pthead-calibrate") + " export " + (dir_ / "none.json").string() + " --format ros");
  EXPECT_EQ(out.code, 1) << out.out;
}

// pthead-synth of a config with sim.scene: a grid session of the scene and
// its truth (no world); pthead-calibrate solve lands near that truth.
TEST_F(Cli, SynthOfASceneThenSolveRecoversTheGroundTruth) {
  std::ifstream in(PTHEAD_SOURCE_DIR "/config/sim-scene-far.json");
  nlohmann::json config = nlohmann::json::parse(in);
  config["sim"]["image_size"] = {640, 480};
  config["sim"]["intrinsics"] = {{"ku", 700}, {"kv", 700}, {"u0", 320}, {"v0", 240}};
  config["calibration"]["scene"]["focal_px"] = 690;
  std::ofstream(dir_ / "scene.json") << config.dump();
  const fs::path s = dir_ / "scene";
  const std::string synth =
      Bin("pthead-synth") + " --config " + (dir_ / "scene.json").string() + " --out " + s.string();
  Outcome r = Sh(synth + " --grid 4,4 --span 12,12");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("(16 views of the scene) and truth.json"), std::string::npos) << r.out;
  const nlohmann::json session = nlohmann::json::parse(std::ifstream(s / "session.json"));
  EXPECT_EQ(session["target"], "scene");
  EXPECT_EQ(session["scene"]["start"]["intrinsics"]["ku"], 690);
  const nlohmann::json truth = nlohmann::json::parse(std::ifstream(s / "truth.json"));
  EXPECT_TRUE(truth["camera_from_world"].is_null());
  r = Sh(Bin("pthead-calibrate") + " solve " + s.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json result = nlohmann::json::parse(std::ifstream(s / "calibration.json"));
  EXPECT_EQ(result["target"], "scene");
  for (const char* k : {"ku", "kv", "u0", "v0"}) {
    EXPECT_NEAR(result["intrinsics"][k].get<double>(), truth["intrinsics"][k].get<double>(), 1.0)
        << k;
  }
  // Without the drawings there is nothing to start from.
  config["calibration"].erase("scene");
  std::ofstream(dir_ / "scene.json") << config.dump();
  r = Sh(synth + " --grid 3,3");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("calibration.scene.focal_px and offset_m"), std::string::npos) << r.out;
}

// pthead-calibrate compare: two calibrations of one head are consistent;
// one of the camera turned a degree on its mount is not (exit 4); files
// that cannot be compared are exit 1 with the reason.
TEST_F(Cli, CompareTellsCalibrationsThatAgreeFromAMovedCamera) {
  auto calibrate = [&](const std::string& name, const std::string& config,
                       const std::string& start) {
    const fs::path s = dir_ / name;
    const Outcome synth =
        Sh(Bin("pthead-synth") + " --config " + config + " --out " + s.string() + start);
    EXPECT_EQ(synth.code, 0) << synth.out;
    const Outcome solve = Sh(Bin("pthead-calibrate") + " solve " + s.string());
    EXPECT_EQ(solve.code, 0) << solve.out;
    return (s / "calibration.json").string();
  };
  const std::string a = calibrate("a", Config(), " --pan0 1 --tilt0 0.5");
  const std::string b = calibrate("b", Config(), " --pan0 -1 --tilt0 -0.3");
  std::ifstream in(Config());
  nlohmann::json turned = nlohmann::json::parse(in);
  const double r = 1.0 * 3.14159265358979 / 180;
  turned["sim"]["camera_from_robot"]["R"] = {
      {std::cos(r), 0, std::sin(r)}, {0, 1, 0}, {-std::sin(r), 0, std::cos(r)}};
  std::ofstream(dir_ / "turned.json") << turned.dump();
  const std::string c = calibrate("c", (dir_ / "turned.json").string(), "");
  const std::string compare = Bin("pthead-calibrate") + " compare ";
  Outcome out = Sh(compare + a + " " + b);
  EXPECT_EQ(out.code, 0) << out.out;
  EXPECT_NE(out.out.find("verdict:      consistent (factor "), std::string::npos) << out.out;
  EXPECT_NE(out.out.find("projection:   a point at 5 m"), std::string::npos) << out.out;
  out = Sh(compare + a + " " + c + " --json");
  EXPECT_EQ(out.code, 4) << out.out;
  const nlohmann::json j = nlohmann::json::parse(out.out);
  EXPECT_EQ(j["verdict"], "inconsistent");
  EXPECT_GT(j["pointing"]["factor"].get<double>(), 3.0) << out.out;
  EXPECT_GT(j["factor"].get<double>(), 2.0) << out.out;
  out = Sh(compare + a + " " + c);
  EXPECT_EQ(out.code, 4) << out.out;
  EXPECT_NE(out.out.find("verdict:      inconsistent: factor "), std::string::npos) << out.out;
  // Another image size; a file that is not there.
  nlohmann::json small = nlohmann::json::parse(std::ifstream(b));
  small["image_size"] = {640, 480};
  std::ofstream(dir_ / "small.json") << small.dump();
  out = Sh(compare + a + " " + (dir_ / "small.json").string());
  EXPECT_EQ(out.code, 1) << out.out;
  EXPECT_NE(out.out.find("images of different sizes (1280x960 and 640x480)"), std::string::npos)
      << out.out;
  out = Sh(compare + a + " " + (dir_ / "none.json").string());
  EXPECT_EQ(out.code, 1) << out.out;
  out = Sh(compare + a + " " + b + " --max-factor 0.5");
  EXPECT_EQ(out.code, 2) << out.out;
}

// pthead-synth renders the head its config's sim.pan_tilt builds, and
// writes the truth in the frames of the axes kinematics; pthead-calibrate
// says the axes are not ideal, and with --kinematics axes finds them.
TEST_F(Cli, SynthOfAHeadBuiltToAToleranceAndTheKinematicsOption) {
  std::ifstream shipped(Config());
  nlohmann::json config = nlohmann::json::parse(shipped);
  config["sim"]["pan_tilt"] = {{"axis_skew_deg", 0.3}, {"tilt_axis_offset_m", {0, 0.02, 0.01}}};
  const fs::path file = dir_ / "skewed.json";
  std::ofstream(file) << config.dump();
  const fs::path s = dir_ / "session";
  const Outcome synth =
      Sh(Bin("pthead-synth") + " --config " + file.string() + " --out " + s.string());
  ASSERT_EQ(synth.code, 0) << synth.out;
  std::ifstream truth_in(s / "truth.json");
  const auto truth = nlohmann::json::parse(truth_in);
  EXPECT_EQ(truth["kinematics"]["model"], "axes");
  EXPECT_NEAR(truth["kinematics"]["axis_skew_deg"].get<double>(), 0.3, 1e-12);
  EXPECT_NEAR(truth["kinematics"]["axis_offset_m"].get<double>(), 0.01, 1e-12);
  EXPECT_NEAR(truth["camera_from_robot"]["t"][1].get<double>(), 0.07, 1e-12);  // 0.05 + 0.02

  const Outcome solve = Sh(Bin("pthead-calibrate") + " solve " + s.string() + " --kinematics axes");
  ASSERT_EQ(solve.code, 0) << solve.out;
  EXPECT_NE(solve.out.find("kinematics:   axes, tilt axis skew"), std::string::npos) << solve.out;
  EXPECT_EQ(solve.out.find("warning"), std::string::npos) << solve.out;
  std::ifstream in(s / "calibration.json");
  const auto result = nlohmann::json::parse(in);
  // 4 sigmas, as above: on three rendered views the detector's systematic
  // error adds a bias of up to 2 sigmas (bench/axes_bench, docs/calibration.md).
  for (const char* key : {"axis_skew_deg", "axis_offset_m"}) {
    const double v = result["kinematics"][key], t = truth["kinematics"][key];
    const double sd = result["stddev"]["kinematics"][key];
    EXPECT_LT(std::abs(v - t), 4 * sd) << key << ": " << v << " +- " << sd << " vs " << t;
  }
  const double ty = result["camera_from_robot"]["t"][1];
  const double sty = result["stddev"]["camera_from_robot"]["translation_m"][1];
  EXPECT_LT(std::abs(ty - 0.07), 4 * sty) << ty << " +- " << sty;

  const Outcome ideal = Sh(Bin("pthead-calibrate") + " solve " + s.string() + " --output " +
                           (dir_ / "ideal.json").string());
  ASSERT_EQ(ideal.code, 0) << ideal.out;
  EXPECT_NE(ideal.out.find("kinematics:   ideal"), std::string::npos) << ideal.out;
  EXPECT_NE(ideal.out.find("warning:      the pan-tilt axes are not ideal"), std::string::npos)
      << ideal.out;
  const Outcome bad = Sh(Bin("pthead-calibrate") + " solve " + s.string() + " --kinematics real");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("unknown --kinematics 'real' (use \"ideal\" or \"axes\")"),
            std::string::npos)
      << bad.out;
}

TEST_F(Cli, DetectPrintsCornersOrTheReason) {
  const fs::path s = dir_ / "session";
  ASSERT_EQ(Sh(Bin("pthead-synth") + " --config " + Config() + " --out " + s.string()).code, 0);
  const Outcome found = Sh(Bin("pthead-calibrate") + " detect " + (s / "view-0.png").string() +
                           " --chart chessboard:9x6");
  ASSERT_EQ(found.code, 0) << found.out;
  const auto j = nlohmann::json::parse(found.out);
  EXPECT_TRUE(j["found"].get<bool>());
  EXPECT_EQ(j["points"].size(), 54u);
  const Outcome missing = Sh(Bin("pthead-calibrate") + " detect " + (s / "view-0.png").string() +
                             " --chart chessboard:7x4");
  ASSERT_EQ(missing.code, 0);
  EXPECT_FALSE(nlohmann::json::parse(missing.out)["found"].get<bool>());
  const Outcome bad_chart =
      Sh(Bin("pthead-calibrate") + " detect " + (s / "view-0.png").string() + " --chart board");
  EXPECT_EQ(bad_chart.code, 2);  // a bad command line, as docs/cli.md says
  EXPECT_NE(bad_chart.out.find("chessboard:COLSxROWS"), std::string::npos);
  const Outcome circles = Sh(Bin("pthead-calibrate") + " detect " + (s / "view-0.png").string() +
                             " --chart circles:9x6");
  EXPECT_EQ(circles.code, 2) << circles.out;
  // A limit of one's own; then a 74-byte PNG that claims 40000x40000 pixels,
  // as a view of a session too: a sentence and exit 1, never an abort.
  const Outcome small = Sh(Bin("pthead-calibrate") + " detect " + (s / "view-0.png").string() +
                           " --chart chessboard:9x6 --max-image-pixels 1000000");
  EXPECT_EQ(small.code, 1) << small.out;
  EXPECT_NE(small.out.find("1280x960 pixels, more than the 1000000 allowed"), std::string::npos)
      << small.out;
  const std::string bomb = Sh("printf '\\211PNG\\r\\n\\032\\n\\0\\0\\0\\rIHDR\\0\\0\\234\\100"
                              "\\0\\0\\234\\100\\010\\0\\0\\0\\0' > " +
                              (s / "view-1.png").string())
                               .out;
  ASSERT_EQ(fs::file_size(s / "view-1.png"), 29u) << bomb;
  for (const std::string& command :
       {" detect " + (s / "view-1.png").string() + " --chart chessboard:9x6",
        " solve " + s.string()}) {
    const Outcome r = Sh(Bin("pthead-calibrate") + command);
    EXPECT_EQ(r.code, 1) << command << ": " << r.out;
    EXPECT_NE(r.out.find("40000x40000 pixels, more than the 40000000 allowed"), std::string::npos)
        << r.out;
  }
}

// pthead-calibrate links neither OpenCV nor Cairo: a session of measured
// points is solved without them, and only images (a view of an image, a
// report, detect) load the images module, and OpenCV with it. Without the
// module, those say what is missing, and points still solve.
TEST_F(Cli, CalibrateLoadsOpenCvOnlyForImages) {
  EXPECT_EQ(Sh("readelf -d " + Bin("pthead-calibrate") + " | grep -c -E 'opencv|cairo'").out,
            "0\n");
  const fs::path points = dir_ / "points", images = dir_ / "images";
  nlohmann::json config = nlohmann::json::parse(std::ifstream(Config()));
  nlohmann::json grid = nlohmann::json::array();
  for (int j = 0; j < 6; ++j) {
    for (int i = 0; i < 9; ++i) grid.push_back({i * 0.025, j * 0.025, 0.0});
  }
  config["chart"] = {{"type", "points"}, {"points", grid}};
  std::ofstream(dir_ / "points.json") << config.dump();
  ASSERT_EQ(Sh(Bin("pthead-synth") + " --config " + (dir_ / "points.json").string() + " --out " +
               points.string())
                .code,
            0);
  ASSERT_EQ(Sh(Bin("pthead-synth") + " --config " + Config() + " --out " + images.string()).code,
            0);
  // The objects the loader maps (LD_DEBUG=files names each one).
  auto loaded = [&](const std::string& command) {
    const Outcome r =
        Sh("LD_DEBUG=files " + command + " 2>&1 >/dev/null | grep -c 'file=.*opencv'");
    return r.out != "0\n";
  };
  const std::string solve = Bin("pthead-calibrate") + " solve ";
  EXPECT_FALSE(loaded(solve + points.string() + " -o " + (dir_ / "p.json").string()));
  EXPECT_TRUE(loaded(solve + images.string() + " -o " + (dir_ / "i.json").string()));
  EXPECT_TRUE(loaded(solve + points.string() + " -o " + (dir_ / "p.json").string() + " --report " +
                     (dir_ / "report").string()));

  // The tool alone, its module not beside it.
  const fs::path alone = dir_ / "alone" / "bin" / "pthead-calibrate";
  fs::create_directories(alone.parent_path());
  fs::copy_file(Bin("pthead-calibrate"), alone);
  const Outcome solved =
      Sh(alone.string() + " solve " + points.string() + " -o " + (dir_ / "alone.json").string());
  EXPECT_EQ(solved.code, 0) << solved.out;
  EXPECT_TRUE(fs::exists(dir_ / "alone.json"));
  for (const std::string& command :
       {" solve " + images.string() + " -o " + (dir_ / "x.json").string(),
        " solve " + points.string() + " -o " + (dir_ / "x.json").string() + " --report " +
            (dir_ / "r").string(),
        " detect " + (images / "view-0.png").string() + " --chart chessboard:9x6"}) {
    const Outcome r = Sh(alone.string() + command);
    EXPECT_EQ(r.code, 1) << command << ": " << r.out;
    EXPECT_NE(r.out.find("images need pthead's images module, which did not load: "),
              std::string::npos)
        << r.out;
    EXPECT_NE(r.out.find("pthead-calibrate-images.so"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("reinstall pthead"), std::string::npos) << r.out;
  }
  // A module of another kind in its place is refused, not called.
  const fs::path module = alone.parent_path() / PTHEAD_IMAGES_MODULE;
  fs::create_directories(module.parent_path());
  fs::copy_file("/lib/x86_64-linux-gnu/libz.so.1", module);
  const Outcome wrong =
      Sh(alone.string() + " solve " + images.string() + " -o " + (dir_ / "x.json").string());
  EXPECT_EQ(wrong.code, 1) << wrong.out;
  EXPECT_NE(wrong.out.find("is not pthead's images module"), std::string::npos) << wrong.out;
}

TEST_F(Cli, SolveErrorsAreOneClearSentence) {
  Outcome r = Sh(Bin("pthead-calibrate") + " solve " + (dir_ / "nothing").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("not a session folder"), std::string::npos) << r.out;
  std::ofstream(dir_ / "session.json") << "{\"format\": \"pthead-session/1\"";
  r = Sh(Bin("pthead-calibrate") + " solve " + dir_.string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("session.json: not valid JSON"), std::string::npos) << r.out;
  for (const char* bad : {" --method foo", " --model foo"}) {
    r = Sh(Bin("pthead-calibrate") + " solve " + dir_.string() + bad);
    EXPECT_EQ(r.code, 2) << bad << ": " << r.out;
    EXPECT_NE(r.out.find("unknown --m"), std::string::npos) << r.out;
  }
  r = Sh(Bin("pthead-calibrate") + " solve " + dir_.string() + " --pose-prior-deg -1");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("--pose-prior-deg: must be a number above 0, got -1"), std::string::npos)
      << r.out;
  r = Sh(Bin("pthead-calibrate") + " solve " + dir_.string() + " --method newton");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("unknown --method 'newton'"), std::string::npos) << r.out;
}

// The simulated PTU serves until interrupted, and stops cleanly on SIGTERM.
TEST_F(Cli, SimPtuServesUntilTerminated) {
  const std::string link = (dir_ / "ptu").string();
  const Outcome r =
      Sh("timeout --preserve-status -s TERM 1 " + Bin("pthead-sim-ptu") + " --link " + link);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("serving a simulated PTU at " + link), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("stopped"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(link));
}

TEST_F(Cli, CtlSaysWhenNoDaemonRuns) {
  const Outcome r = Sh(Bin("ptheadctl") + " --socket " + (dir_ / "none.sock").string() + " status");
  EXPECT_EQ(r.code, 3);
  EXPECT_NE(r.out.find("is ptheadd running?"), std::string::npos) << r.out;
}

// ptheadctl against a running daemon: each subcommand, its output and exit code.
TEST_F(Cli, CtlDrivesTheDaemon) {
  nlohmann::json config = pthead::test::FastSimConfig(dir_, PTHEAD_SOURCE_DIR);
  pthead::test::Daemon daemon(dir_, config, Bin("ptheadd"));
  ASSERT_EQ(daemon.error(), "");
  const std::string ctl = Bin("ptheadctl") + " --socket " + daemon.socket() + " ";
  Outcome r = Sh(ctl + "status");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("state:        idle"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("calibration:  none"), std::string::npos) << r.out;
  r = Sh(ctl + "--json move --pan 5 --tilt 0");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(nlohmann::json::parse(r.out)["pan_steps"], 694);
  r = Sh(ctl + "move --pan 500");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("(code -32001)"), std::string::npos) << r.out;
  r = Sh(ctl + "move");
  EXPECT_EQ(r.code, 2) << r.out;
  r = Sh(ctl + "calibration show");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("there is no calibration yet"), std::string::npos) << r.out;
  r = Sh(ctl + "calibrate --wait");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("100% done"), std::string::npos) << r.out;
  // The members pthead-calibrate prints, each rounded to its sigma.
  for (const char* text :
       {"\nku:           1", "camera_from_robot (hand-eye)\n  rotation (deg):   ",
        "camera_from_world (view 0)\n  rotation (deg):   ", "  translation (m):  ",
        "kinematics:   ideal", "rms:          0.0", "verdict:      usable\n"}) {
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  }
  EXPECT_EQ(r.out.find("camera_from_robot t: ["), std::string::npos) << r.out;  // raw numbers
  {
    // ku to its sigma's second digit: "1400.8 +- 4.3", never 1400.800 +- 4.292.
    const size_t at = r.out.find("ku:           ");
    const std::string ku = r.out.substr(at + 14, r.out.find('\n', at) - at - 14);
    const size_t pm = ku.find(" +- ");
    ASSERT_NE(pm, std::string::npos) << ku;
    const std::string value = ku.substr(0, pm), sigma = ku.substr(pm + 4);
    const auto decimals = [](const std::string& x) {
      return x.find('.') == std::string::npos ? 0 : x.size() - x.find('.') - 1;
    };
    EXPECT_EQ(decimals(value), decimals(sigma.substr(0, sigma.find(' ')))) << ku;
    EXPECT_LE(decimals(value), 2u) << ku;
  }
  EXPECT_NE(r.out.find("report:       " + (dir_ / "state").string()), std::string::npos) << r.out;
  r = Sh(ctl + "calibration show");
  EXPECT_NE(r.out.find("camera_from_robot (hand-eye)"), std::string::npos) << r.out;
  r = Sh(ctl + "calibration list");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out.rfind("* sessions/", 0), 0u) << r.out;
  EXPECT_NE(r.out.find("  usable: lm, pinhole, ideal, 3 views, rms 0.0"), std::string::npos)
      << r.out;
  const std::string kept = r.out.substr(2, r.out.find(' ', 2) - 2);
  r = Sh(ctl + "calibration use " + kept);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out.rfind("the current calibration is " + kept + "'s again:\ncreated:", 0), 0u)
      << r.out;
  // The one calibration against itself (the current one): no difference.
  r = Sh(ctl + "calibration compare " + kept);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("verdict:      consistent (factor 0.00"), std::string::npos) << r.out;
  EXPECT_NE(
      r.out.find("compared:     " + kept + "\n              " + kept + " (the current one)\n"),
      std::string::npos)
      << r.out;
  r = Sh(ctl + "calibration compare " + kept + " --range 0");
  EXPECT_EQ(r.code, 2) << r.out;
  r = Sh(ctl + "calibration use sessions/none");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("sessions/none keeps no calibration"), std::string::npos) << r.out;
  r = Sh(ctl + "calibration report");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(r.out.substr(0, r.out.size() - 1))) << r.out;
  r = Sh(ctl + "--json calibration show");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(nlohmann::json::parse(r.out)["format"], "pthead-calibration/1");
  // Verify on new views, then the same offline from the session it saved.
  r = Sh(ctl + "verify --wait");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("100% done"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("verdict:      ok (factor "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("view 3 "), std::string::npos) << r.out;
  r = Sh(ctl + "--json verify --wait --views 3");
  ASSERT_EQ(r.code, 0) << r.out;
  // The result is the last line (the progress went to stderr before it).
  const size_t last = r.out.rfind('\n', r.out.size() - 2);
  const nlohmann::json verified =
      nlohmann::json::parse(r.out.substr(last == std::string::npos ? 0 : last + 1));
  const std::string offline = Bin("pthead-calibrate") + " verify " +
                              (dir_ / "state" / "calibration.json").string() + " " +
                              verified["session_path"].get<std::string>();
  r = Sh(offline + " --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json again = nlohmann::json::parse(r.out);
  EXPECT_NEAR(again["factor"].get<double>(), verified["factor"].get<double>(), 1e-9);
  EXPECT_EQ(again["views"].size(), 3u);
  // The camera 1 cm off where the calibration has it: exit 4.
  nlohmann::json moved = nlohmann::json::parse(std::ifstream(dir_ / "state" / "calibration.json"));
  moved["camera_from_robot"]["t"][0] = moved["camera_from_robot"]["t"][0].get<double>() + 0.01;
  std::ofstream(dir_ / "moved.json") << moved.dump();
  r = Sh(Bin("pthead-calibrate") + " verify " + (dir_ / "moved.json").string() + " " +
         verified["session_path"].get<std::string>());
  EXPECT_EQ(r.code, 4) << r.out;
  EXPECT_NE(r.out.find("verdict:      worse than expected: factor "), std::string::npos) << r.out;
  r = Sh(offline + " --tolerance 0.5");
  EXPECT_EQ(r.code, 2) << r.out;
  r = Sh(Bin("pthead-calibrate") + " verify " + (dir_ / "none.json").string() + " " +
         verified["session_path"].get<std::string>());
  EXPECT_EQ(r.code, 1) << r.out;
  r = Sh(ctl + "verify --views 2");
  EXPECT_EQ(r.code, 2) << r.out;
  r = Sh(ctl + "point --pixel 700 500");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("; the point is predicted at ("), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(" px +- 0.0"), std::string::npos) << r.out;
  r = Sh(ctl + "--json point --world 0.1 0.0625 0");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(nlohmann::json::parse(r.out)["predicted_error_px"].is_number()) << r.out;
  r = Sh(ctl + "point --world 0 -5 0.5");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("(code -32001)"), std::string::npos) << r.out;
  for (const char* bad : {"point", "point --pixel 1", "point --pixel 1 2 --world 1 2 3",
                          "point --world 1 2 3 --depth 1", "point --pixel 1 2 --depth 0"}) {
    r = Sh(ctl + bad);
    EXPECT_EQ(r.code, 2) << bad << ": " << r.out;
  }
  r = Sh(ctl + "calibration export --format ros");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("camera_name: pthead"), std::string::npos) << r.out;
  r = Sh(ctl + "calibration export --format tf -o " + (dir_ / "tf.txt").string());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out, "wrote " + (dir_ / "tf.txt").string() + " (tf)\n");
  EXPECT_TRUE(fs::exists(dir_ / "tf.txt"));
  EXPECT_FALSE(fs::exists(dir_ / "tf.txt.tmp"));
  ExpectEachNodeRefused(ctl + "calibration export --format ros");
  r = Sh(ctl + "calibration export --format png");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("(code -32602)"), std::string::npos) << r.out;
  r = Sh(ctl + "calibration export");
  EXPECT_EQ(r.code, 2) << r.out;
  r = Sh(ctl + "--json job get 1");
  EXPECT_EQ(nlohmann::json::parse(r.out)["state"], "done");
  r = Sh(ctl + "calibrate --wait --motions '[{\"pan_deg\": 60}, {\"tilt_deg\": 5}]'");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("job 4 failed: chart not found in view 1 (2 of 3)"), std::string::npos)
      << r.out;
  r = Sh(ctl + "subscribe position --seconds 1 & sleep 0.3; " + ctl + "move --pan 1; wait");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"topic\":\"position\""), std::string::npos) << r.out;
  r = Sh(ctl + "--json capture --path ctl.png");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(dir_ / "state" / "captures" / "ctl.png"));
  // Without --json, a sentence each.
  r = Sh(ctl + "move --pan 2 --tilt 0");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out, "at pan 2.0016 deg (278 steps), tilt 0.0000 deg (0 steps)\n");
  r = Sh(ctl + "capture --path ctl2.png");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out, "saved " + (dir_ / "state" / "captures" / "ctl2.png").string() +
                       " (1280x960, 8-bit); the chart is in view\n");
  r = Sh(ctl + "home");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out, "homed: at pan 0.0000 deg (0 steps), tilt 0.0000 deg (0 steps)\n");
  r = Sh(ctl + "stop");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out, "stopped at pan 0.0000 deg (0 steps), tilt 0.0000 deg (0 steps)\n");
  EXPECT_EQ(daemon.Terminate(), 0);
}

// What ptheadctl refuses itself (exit 2), and what it says when the daemon
// refuses it, cannot be reached, or does not answer.
// calibrate --planned: the prediction before the head moves (after the
// paper's sequence, with no calibration yet), the achieved sigmas after.
TEST_F(Cli, CtlCalibratesOnPlannedViews) {
  nlohmann::json config = pthead::test::FastSimConfig(dir_, PTHEAD_SOURCE_DIR);
  pthead::test::Daemon daemon(dir_, config, Bin("ptheadd"));
  ASSERT_EQ(daemon.error(), "");
  const std::string ctl = Bin("ptheadctl") + " --socket " + daemon.socket() + " ";
  Outcome r = Sh(ctl + "calibrate --views 4");
  EXPECT_EQ(r.code, 2) << r.out;  // --views needs --planned
  r = Sh(ctl + "calibrate --planned --views 4");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* text : {"no calibration yet: the daemon ran the paper's sequence first",
                           "paper's sequence", "planned, 4 views", "sigma ku (px)",
                           "hand-eye t (mm)", "predicted", "achieved", "100% done"}) {
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  }
  r = Sh(ctl + "--json calibration plan --views 5 --objective hand_eye");
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json plan = nlohmann::json::parse(r.out);
  EXPECT_EQ(plan["views"], 5);
  EXPECT_EQ(plan["estimate"]["paper_sequence_run"], false);
  // Within a bound the frames a view are chosen, unless given.
  r = Sh(ctl + "calibration plan --views 6 --max-seconds 600");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* text :
       {"planned, 6 views of 4 frames", "frames a view chosen within max_seconds",
        "paper's sequence  planned, 6 views of 4 frames"}) {  // headers apart
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  }
  r = Sh(ctl + "calibration plan --views 6 --max-seconds 600 --frames-per-view 2");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("planned, 6 views of 2 frames"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("chosen"), std::string::npos) << r.out;
  r = Sh(ctl + "calibration plan --objective fastest");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("objective must be"), std::string::npos) << r.out;
}

// ptheadctl calibrate --scene on a head with no chart in view, then
// pthead-calibrate solve of its session: the same calibration offline.
TEST_F(Cli, CtlCalibratesOnTheSceneAndSolveDoesTheSameOffline) {
  nlohmann::json config = pthead::test::FastSimConfig(dir_, PTHEAD_SOURCE_DIR);
  config["sim"]["image_size"] = {640, 480};
  config["sim"]["intrinsics"] = {{"ku", 700}, {"kv", 700}, {"u0", 320}, {"v0", 240}};
  config["sim"]["render"]["supersampling"] = 2;
  config["sim"]["scene"] = {{"surroundings", "near"}, {"seed", 2}};
  config["calibration"]["scene"] = {{"focal_px", 710}, {"offset_m", {0.0, -0.05, 0.03}}};
  pthead::test::Daemon daemon(dir_, config, Bin("ptheadd"));
  ASSERT_EQ(daemon.error(), "");
  const std::string ctl = Bin("ptheadctl") + " --socket " + daemon.socket() + " ";
  Outcome r = Sh(ctl + "calibrate --grid 3,3");
  EXPECT_EQ(r.code, 2) << r.out;  // --grid needs --scene
  r = Sh(ctl + "calibrate --scene --grid 3,3 --span 10,8 --wait");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* text :
       {"scene:        9 views (3 x 3 over +-10 deg of pan and +-8 of tilt)",
        "the offset's length 0.0583 m held, from the config (calibration.scene.offset_m)",
        "the checks' reference: sessions/",
        "camera_from_world (view 0)\n  none: calibrated on the scene, without a chart",
        "100% done"}) {
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  }
  const nlohmann::json online = nlohmann::json::parse(Sh(ctl + "--json calibration show").out);
  ASSERT_EQ(online["target"], "scene") << online.dump();
  const fs::path session = dir_ / "state" / online["session"].get<std::string>();
  const fs::path offline = dir_ / "offline.json";
  r = Sh(Bin("pthead-calibrate") + " solve " + session.string() + " -o " + offline.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("scene:        9 views,"), std::string::npos) << r.out;
  const nlohmann::json solved = nlohmann::json::parse(std::ifstream(offline));
  EXPECT_EQ(solved["target"], "scene");
  EXPECT_EQ(solved["scene"]["tracks"], online["scene"]["tracks"]);
  for (const char* k : {"ku", "kv", "u0", "v0"}) {
    EXPECT_NEAR(solved["intrinsics"][k].get<double>(), online["intrinsics"][k].get<double>(), 1e-6)
        << k;
  }
  r = Sh(Bin("pthead-calibrate") + " solve " + session.string() + " --model opencv5 -o " +
         offline.string());
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("a scene's session is solved with the pinhole model"), std::string::npos)
      << r.out;

  // The check without a chart: the calibration recorded its first
  // reference from its own views; a new reference, then a check; all three
  // in the history.
  r = Sh(ctl + "verify --scene --views 4");
  EXPECT_EQ(r.code, 2) << r.out;  // --views is the chart's
  r = Sh(ctl + "verify --scene --reference --span 6,6 --wait");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("verdict:      reference recorded: the scene at 4 poses"), std::string::npos)
      << r.out;
  r = Sh(ctl + "verify --scene --wait");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* text : {"verdict:      ok (factor ", "change ku     ", "camera turn   x "}) {
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  }
  r = Sh(ctl + "calibration history");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find(": 3 checks"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("scene reference"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("scene ok        factor "), std::string::npos) << r.out;
  r = Sh(ctl + "calibration list");
  EXPECT_NE(r.out.find("; verified ok (factor"), std::string::npos) << r.out;
}

TEST_F(Cli, CtlRefusesBadCommandsAndSaysWhyTheDaemonDidNotServeIt) {
  const std::string ctl = Bin("ptheadctl") + " --socket " + (dir_ / "none.sock").string() + " ";
  Outcome r = Sh(ctl + "nosuch");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("unknown command \"nosuch\"; the commands are status, move, stop, home"),
            std::string::npos)
      << r.out;
  for (const char* bad : {"move --pan nan", "move --tilt inf", "move --pan 1e400",
                          "subscribe --count 0", "subscribe --seconds -1", "--timeout -1 status"}) {
    r = Sh(ctl + bad);
    EXPECT_EQ(r.code, 2) << bad << ": " << r.out;
  }

  nlohmann::json config = pthead::test::FastSimConfig(dir_, PTHEAD_SOURCE_DIR);
  config["server"] = {{"max_clients", 1}};
  pthead::test::Daemon daemon(dir_, config, Bin("ptheadd"));
  ASSERT_EQ(daemon.error(), "");
  const std::string live = Bin("ptheadctl") + " --socket " + daemon.socket() + " ";
  {
    pthead::test::RpcClient holder(daemon.socket());
    ASSERT_TRUE(holder.Call("status").contains("result"));
    r = Sh(live + "status");
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find("status failed: too many clients (1); try again later (code -32000)"),
              std::string::npos)
        << r.out;
    r = Sh(live + "stop");  // a stop always gets through
    EXPECT_EQ(r.code, 0) << r.out;
  }
  if (::geteuid() == 0) {
    ::chmod(daemon.socket().c_str(), 0600);
    // The build folder may sit where nobody cannot enter (a 0700 home, a
    // mktemp -d checkout): run a copy from the test's own folder.
    const fs::path copy = dir_ / "ptheadctl";
    fs::copy_file(Bin("ptheadctl"), copy, fs::copy_options::overwrite_existing);
    fs::permissions(copy, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                              fs::perms::others_read | fs::perms::others_exec);
    r = Sh("su nobody -s /bin/sh -c '" + copy.string() + " --socket " + daemon.socket() +
           " status'");
    EXPECT_EQ(r.code, 3) << r.out;
    EXPECT_NE(r.out.find("Permission denied (this user may not use ptheadd's socket"),
              std::string::npos)
        << r.out;
    ::chmod(daemon.socket().c_str(), 0660);
  }
  ASSERT_EQ(::kill(daemon.pid(), SIGSTOP), 0);
  const auto t0 = std::chrono::steady_clock::now();
  r = Sh(live + "--timeout 1 status");
  const auto waited = std::chrono::steady_clock::now() - t0;
  ::kill(daemon.pid(), SIGCONT);
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_NE(r.out.find("ptheadd did not answer status within 1 s"), std::string::npos) << r.out;
  EXPECT_LT(waited, std::chrono::seconds(5));
  EXPECT_EQ(daemon.Terminate(), 0);
}

TEST_F(Cli, DaemonChecksItsConfig) {
  Outcome r = Sh(Bin("ptheadd") + " --config " + Config() + " --check-config");
  EXPECT_EQ(r.code, 0) << r.out;
  std::ofstream(dir_ / "bad.json") << R"({"chart": {"type": "chessboard", "inner_corners": [9, 6],
    "square_size_m": 0.025}, "camera": {"driver": "usb"}})";
  r = Sh(Bin("ptheadd") + " --config " + (dir_ / "bad.json").string() + " --check-config");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("$.camera.driver: expected one of \"sim\", \"v4l2\", \"aravis\""),
            std::string::npos)
      << r.out;
  // What start-up would refuse, --check-config refuses too.
  std::ofstream(dir_ / "group.json") << R"({"chart": {"type": "chessboard", "inner_corners": [9, 6],
    "square_size_m": 0.025}, "server": {"readonly_group": "no-such-group-here"}})";
  r = Sh(Bin("ptheadd") + " --config " + (dir_ / "group.json").string() + " --check-config");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("server.readonly_group: there is no group \"no-such-group-here\""),
            std::string::npos)
      << r.out;
}

// Command lines the tools read wrong before: nan sent as null, hex taken,
// huge integers clamped, empty names dropped, unknown subcommands unnamed.
// Each is a usage error (exit 2) naming the option, before any daemon is
// asked (there is none at the socket: that would be exit 3).
TEST_F(Cli, BadCommandLinesAreUsageErrorsThatNameTheOption) {
  const std::string ctl = Bin("ptheadctl") + " --socket " + (dir_ / "none.sock").string() + " ";
  const std::string offline = Bin("pthead-calibrate") + " ";
  const std::pair<std::string, std::string> cases[] = {
      {ctl + "verify --tolerance nan", "--tolerance: must be a number from 1 to 100, got nan"},
      {ctl + "calibrate --planned --max-seconds nan", "--max-seconds: must be a number above 0"},
      {ctl + "calibration plan --max-seconds 0", "--max-seconds: must be a number above 0, got 0"},
      {ctl + "calibration plan --image-sigma nan", "--image-sigma: must be a number above 0"},
      {ctl + "move --pan 0x10", "--pan: not a finite decimal number: 0x10"},
      {ctl + "move --pan-steps 99999999999999999999",
       "--pan-steps: not a whole number in range: 99999999999999999999"},
      {ctl + "move --tilt-steps 0x10", "--tilt-steps: not a whole number in range: 0x10"},
      {ctl + "calibration export --format ros --output ''", "--output: must not be empty"},
      {ctl + "calibration export --format tf --parent-frame ''",
       "--parent-frame: must not be empty"},
      {ctl + "calibration nosuch",
       "unknown command \"nosuch\" after calibration; its commands are show, report, plan, "
       "export"},
      {ctl + "job", "a command is needed after job; its commands are get, cancel"},
      {offline + "nosuch",
       "unknown command \"nosuch\"; the commands are solve, export, verify, compare, detect"},
      {offline + "solve " + dir_.string() + " --report ''", "--report: must not be empty"},
      {offline + "solve " + dir_.string() + " --output ''", "--output: must not be empty"},
      {offline + "export c.json --format tf --parent-frame ''",
       "--parent-frame: must not be empty"},
      {offline + "verify c.json " + dir_.string() + " --tolerance nan",
       "--tolerance: must be a number from 1 to 100, got nan"},
  };
  for (const auto& [command, said] : cases) {
    const Outcome r = Sh(command);
    EXPECT_EQ(r.code, 2) << command << ": " << r.out;
    EXPECT_NE(r.out.find(said), std::string::npos) << command << ": " << r.out;
  }
}

// A FIFO named like an image or a session file is refused at once: no tool
// blocks on it waiting for a writer.
TEST_F(Cli, AFifoForAnImageOrASessionIsRefusedNotWaitedOn) {
  const fs::path s = dir_ / "session";
  const Outcome synth = Sh(Bin("pthead-synth") + " --config " + Config() + " --out " + s.string());
  ASSERT_EQ(synth.code, 0) << synth.out;
  const Outcome solved = Sh(Bin("pthead-calibrate") + " solve " + s.string());
  ASSERT_EQ(solved.code, 0) << solved.out;
  fs::remove(s / "view-1.png");
  ASSERT_EQ(::mkfifo((s / "view-1.png").c_str(), 0644), 0);
  for (const std::string& command :
       {Bin("pthead-calibrate") + " solve " + s.string() + " -o " + (dir_ / "c.json").string(),
        Bin("pthead-calibrate") + " detect " + (s / "view-1.png").string() +
            " --chart chessboard:9x6",
        Bin("pthead-calibrate") + " verify " + (s / "calibration.json").string() + " " +
            s.string()}) {
    const Outcome r = Sh("timeout 20 " + command);
    EXPECT_EQ(r.code, 1) << command << ": " << r.out;
    EXPECT_NE(r.out.find("view-1.png: it is a FIFO, not a regular file"), std::string::npos)
        << command << ": " << r.out;
  }
  fs::rename(s / "session.json", dir_ / "session.json");
  ASSERT_EQ(::mkfifo((s / "session.json").c_str(), 0644), 0);
  const Outcome r = Sh("timeout 20 " + Bin("pthead-calibrate") + " solve " + s.string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("session.json: it is a FIFO"), std::string::npos) << r.out;
}

}  // namespace
