// Helpers shared by the test suites.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

namespace pthead::test {

// A path unique to the running test, in the system's temporary folder:
// pthead-<pid>-<suite>.<test><suffix>. CTest runs binaries in parallel, so
// the pid and the suite both count.
inline std::filesystem::path TestPath(const std::string& suffix = "") {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return std::filesystem::temp_directory_path() /
         ("pthead-" + std::to_string(::getpid()) + "-" + info->test_suite_name() + "." +
          info->name() + suffix);
}

// A fixture with a fresh folder for each test, removed when it ends.
class TempDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TestPath();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
};

// A shell command's exit code and its stdout and stderr, together.
struct Outcome {
  int code = -1;
  std::string out;
};

inline Outcome Sh(const std::string& command) {
  Outcome r;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace pthead::test
