// The state folder: what a kill in the middle of a write leaves is removed
// at start-up, and a session appears whole or not at all.
#include "pthead/daemon/store.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <fstream>
#include <optional>

#include "pthead/image/codec.h"
#include "test_support.h"

namespace pthead::daemon {
namespace {

namespace fs = std::filesystem;

class StoreTest : public test::TempDirTest {};

TEST_F(StoreTest, OpeningRemovesWhatAnUnfinishedWriteLeft) {
  const fs::path sessions = dir_ / "sessions";
  fs::create_directories(sessions / "2026-12-16T07-00-00.000Z");  // an empty reservation
  fs::create_directories(sessions / ".2026-12-16T07-00-00.000Z.partial");
  std::ofstream(sessions / ".2026-12-16T07-00-00.000Z.partial" / ".view-0.png.Ab12Cd") << "x";
  fs::create_directories(sessions / "2026-12-15T07-00-00.000Z");  // a whole one
  std::ofstream(sessions / "2026-12-15T07-00-00.000Z" / "session.json") << "{}";
  // Older daemons wrote the report after the session: a kill left an empty
  // or unfinished report/ and temporaries inside a whole session.
  const fs::path old = sessions / "2026-12-14T07-00-00.000Z";
  fs::create_directories(old / "report");
  std::ofstream(old / "session.json") << "{}";
  std::ofstream(old / ".view-1.png.Zz99Yy") << "x";
  std::ofstream(old / "report" / "view-0.png") << "x";
  std::ofstream(old / "report" / ".view-1.png.Aa11Bb") << "x";
  const fs::path done = sessions / "2026-12-13T07-00-00.000Z";
  fs::create_directories(done / "report");
  std::ofstream(done / "session.json") << "{}";
  std::ofstream(done / "report" / "index.html") << "x";
  std::ofstream(done / "report" / ".rms.svg.Cc22Dd") << "x";
  fs::create_directories(dir_ / "captures");
  std::ofstream(dir_ / "captures" / ".shot.png.Xy34Zw") << "x";
  std::ofstream(dir_ / "captures" / "shot.png") << "x";
  std::ofstream(dir_ / ".calibration.json.Qw56Er") << "x";

  auto store = Store::Open(dir_);
  ASSERT_TRUE(store.ok()) << store.error().message;
  std::vector<std::string> left;
  for (const auto& e : fs::recursive_directory_iterator(dir_)) {
    left.push_back(fs::relative(e.path(), dir_).string());
  }
  std::sort(left.begin(), left.end());
  EXPECT_EQ(
      left,
      (std::vector<std::string>{
          "captures", "captures/shot.png", "ptheadd.lock", "sessions",
          "sessions/2026-12-13T07-00-00.000Z", "sessions/2026-12-13T07-00-00.000Z/report",
          "sessions/2026-12-13T07-00-00.000Z/report/index.html",
          "sessions/2026-12-13T07-00-00.000Z/session.json", "sessions/2026-12-14T07-00-00.000Z",
          "sessions/2026-12-14T07-00-00.000Z/session.json", "sessions/2026-12-15T07-00-00.000Z",
          "sessions/2026-12-15T07-00-00.000Z/session.json"}));
}

TEST_F(StoreTest, TheFolderIsLockedWhileAStoreHoldsIt) {
  std::optional<Result<Store>> first(Store::Open(dir_));
  ASSERT_TRUE(first->ok()) << first->error().message;
  auto second = Store::Open(dir_);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().code, ErrorCode::kBusy);
  EXPECT_EQ(second.error().message, "the state folder " + fs::canonical(dir_).string() +
                                        " is in use by another ptheadd (pid " +
                                        std::to_string(::getpid()) +
                                        "); stop it first, or give this one its own state_dir");
  first.reset();  // released with the last copy
  EXPECT_TRUE(Store::Open(dir_).ok());
}

TEST_F(StoreTest, ASessionIsWrittenWhole) {
  auto store = Store::Open(dir_);
  ASSERT_TRUE(store.ok()) << store.error().message;
  calib::Session session;
  session.image_size = {8, 6};
  session.views.resize(2);
  session.views[0].image = "view-0.png";
  session.views[1].image = "view-1.png";
  auto png = image::EncodePng(cv::Mat(6, 8, CV_8UC1, cv::Scalar(7)));
  ASSERT_TRUE(png.ok()) << png.error().message;
  auto folder = store->SaveSession(session, {*png, *png});
  ASSERT_TRUE(folder.ok()) << folder.error().message;
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir_ / "sessions")) {
    names.push_back(e.path().filename().string());
  }
  ASSERT_EQ(names.size(), 1u);  // no .partial folder left beside it
  EXPECT_EQ(names[0], folder->filename().string());
  for (const char* f : {"session.json", "view-0.png", "view-1.png"}) {
    EXPECT_TRUE(fs::exists(*folder / f)) << f;
  }
}

}  // namespace
}  // namespace pthead::daemon
