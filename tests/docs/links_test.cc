// The docs stand alone: every relative link in README.md and docs/ names a
// file of this repository, and none leads out of it (a user has only the
// project, never the folders beside it).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

std::vector<fs::path> Pages() {
  const fs::path root(PTHEAD_SOURCE_DIR);
  std::vector<fs::path> pages = {root / "README.md"};
  for (const auto& e : fs::directory_iterator(root / "docs")) {
    if (e.path().extension() == ".md") pages.push_back(e.path());
  }
  return pages;
}

// `target` without its #anchor, or "" for a link elsewhere (a URL, an anchor).
std::string LocalTarget(const std::string& target) {
  if (target.empty() || target[0] == '#' || target.find("://") != std::string::npos ||
      target.rfind("mailto:", 0) == 0) {
    return "";
  }
  return target.substr(0, target.find('#'));
}

TEST(Docs, EveryRelativeLinkNamesAFileOfTheRepository) {
  const fs::path root = fs::canonical(PTHEAD_SOURCE_DIR);
  int links = 0;
  for (const fs::path& page : Pages()) {
    std::ifstream in(page);
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    // Each markdown link's target: what stands between "](" and ")".
    for (size_t at = text.find("]("); at != std::string::npos; at = text.find("](", at + 2)) {
      const size_t end = text.find_first_of(") \n", at + 2);
      if (end == std::string::npos || text[end] != ')') continue;
      const std::string target = LocalTarget(text.substr(at + 2, end - at - 2));
      if (target.empty()) continue;
      ++links;
      const fs::path resolved = (page.parent_path() / target).lexically_normal();
      const std::string rel = fs::relative(resolved, root).string();
      EXPECT_FALSE(rel.rfind("..", 0) == 0)
          << page.filename() << " links out of the repository: " << target;
      EXPECT_TRUE(fs::exists(resolved)) << page.filename() << " links to a missing " << target;
    }
  }
  EXPECT_GT(links, 10);
}

// Nor by naming a path in prose: ../shared is the developers' folder.
TEST(Docs, NoPageNamesAFolderOutsideTheRepository) {
  for (const fs::path& page : Pages()) {
    std::ifstream in(page);
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    EXPECT_EQ(text.find("../shared"), std::string::npos) << page.filename();
  }
}

}  // namespace
