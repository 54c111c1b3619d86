// Files written whole and only over regular files; files read only when
// regular, without blocking on a FIFO.
#include "pthead/files.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>

#include "test_support.h"

namespace pthead {
namespace {

namespace fs = std::filesystem;

class BaseFiles : public test::TempDirTest {};

std::string Contents(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST_F(BaseFiles, WritesANewFileAndReplacesARegularOne) {
  ASSERT_TRUE(WriteFileAtomically(dir_ / "a.yaml", "one").ok());
  ASSERT_TRUE(WriteFileAtomically(dir_ / "a.yaml", "two").ok());
  EXPECT_EQ(Contents(dir_ / "a.yaml"), "two");
}

TEST_F(BaseFiles, RefusesToReplaceWhatIsNotARegularFile) {
  ASSERT_EQ(::mkfifo((dir_ / "fifo").c_str(), 0644), 0);
  fs::create_directory(dir_ / "folder");
  fs::create_directory_symlink(dir_ / "folder", dir_ / "link-to-folder");
  std::ofstream(dir_ / "target") << "kept";
  fs::create_symlink(dir_ / "target", dir_ / "link-to-file");
  struct Case {
    const char* name;
    const char* kind;
  };
  std::vector<Case> cases = {{"fifo", "a FIFO"},
                             {"folder", "a directory"},
                             {"link-to-folder", "a symlink"},
                             {"link-to-file", "a symlink"}};
  // A character device (mknod mynull c 1 3): only root may make one.
  if (::mknod((dir_ / "mynull").c_str(), S_IFCHR | 0666, makedev(1, 3)) == 0) {
    cases.push_back({"mynull", "a character device"});
  }
  for (const Case& c : cases) {
    const fs::path p = dir_ / c.name;
    const Status st = WriteFileAtomically(p, "x");
    ASSERT_FALSE(st.ok()) << c.name;
    EXPECT_EQ(st.error().code, ErrorCode::kInvalidArgument);
    EXPECT_NE(st.error().message.find(p.string() + ": it is " + c.kind + ", not a regular file"),
              std::string::npos)
        << st.error().message;
    // Still what it was, and no temporary left beside it.
    EXPECT_FALSE(fs::is_regular_file(fs::symlink_status(p))) << c.name;
  }
  EXPECT_EQ(Contents(dir_ / "target"), "kept");
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
  }
}

TEST_F(BaseFiles, ReadsARegularFileWithinItsLimit) {
  std::ofstream(dir_ / "a") << "hello";
  auto r = ReadRegularFile(dir_ / "a", 5);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(*r, "hello");
  auto big = ReadRegularFile(dir_ / "a", 4);
  ASSERT_FALSE(big.ok());
  EXPECT_NE(big.error().message.find("5 bytes, more than the 4 allowed"), std::string::npos)
      << big.error().message;
  auto none = ReadRegularFile(dir_ / "none", 10);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().code, ErrorCode::kNotFound);
}

TEST_F(BaseFiles, RefusesAFifoAtOnceRatherThanWaitingForAWriter) {
  ASSERT_EQ(::mkfifo((dir_ / "view-1.png").c_str(), 0644), 0);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = ReadRegularFile(dir_ / "view-1.png", 1 << 20);
  // A blocking open would never return: no one writes to it.
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("it is a FIFO, not a regular file"), std::string::npos)
      << r.error().message;
  auto folder = ReadRegularFile(dir_, 1 << 20);
  ASSERT_FALSE(folder.ok());
  EXPECT_NE(folder.error().message.find("a directory"), std::string::npos);
}

TEST(BaseTime, NowIsIso8601WithMilliseconds) {
  const std::string t = NowIso8601();
  ASSERT_EQ(t.size(), 24u) << t;
  EXPECT_EQ(t[10], 'T');
  EXPECT_EQ(t[19], '.');
  EXPECT_EQ(t.back(), 'Z');
}

}  // namespace
}  // namespace pthead
