#include "pthead/json_text.h"

#include <nlohmann/json.hpp>
#include <set>
#include <vector>

namespace pthead {
namespace {

using nlohmann::json;

// Walks the text's objects and arrays, keeping each open one's member names
// (objects) or element index (arrays), and stops at the first repeated name.
class DuplicateFinder : public json::json_sax_t {
 public:
  std::optional<std::string> found;

  bool null() override { return Value(); }
  bool boolean(bool) override { return Value(); }
  bool number_integer(number_integer_t) override { return Value(); }
  bool number_unsigned(number_unsigned_t) override { return Value(); }
  bool number_float(number_float_t, const string_t&) override { return Value(); }
  bool string(string_t&) override { return Value(); }
  bool binary(binary_t&) override { return Value(); }
  bool start_object(std::size_t) override {
    Value();
    open_.push_back(Open{true, {}, {}, 0});
    return true;
  }
  bool start_array(std::size_t) override {
    Value();
    open_.push_back(Open{false, {}, {}, kBeforeFirst});
    return true;
  }
  bool end_object() override { return Close(); }
  bool end_array() override { return Close(); }
  bool key(string_t& name) override {
    Open& object = open_.back();
    if (!object.names.insert(name).second) {
      found = PathTo(name);
      return false;  // stops the walk
    }
    object.name = name;
    return true;
  }
  bool parse_error(std::size_t, const std::string&, const json::exception&) override {
    return false;
  }

 private:
  static constexpr size_t kBeforeFirst = static_cast<size_t>(-1);
  struct Open {
    bool object;
    std::set<std::string> names;  // objects: the members named so far
    std::string name;             // objects: the member being read
    size_t index;                 // arrays: the element being read
  };
  // A value starts: in an array, it is the next element.
  bool Value() {
    if (!open_.empty() && !open_.back().object) ++open_.back().index;
    return true;
  }
  bool Close() {
    open_.pop_back();
    return true;
  }
  // $ and the members and elements down to the innermost object's `name`.
  [[nodiscard]] std::string PathTo(const std::string& name) const {
    std::string path = "$";
    for (size_t i = 0; i + 1 < open_.size(); ++i) {
      path += open_[i].object ? "." + open_[i].name : "[" + std::to_string(open_[i].index) + "]";
    }
    return path + "." + name;
  }
  std::vector<Open> open_;
};

}  // namespace

std::optional<size_t> NulByte(std::string_view text) {
  const size_t at = text.find('\0');
  if (at == std::string_view::npos) return std::nullopt;
  return at;
}

std::optional<std::string> DuplicateMember(std::string_view text) {
  DuplicateFinder finder;
  (void)json::sax_parse(text.begin(), text.end(), &finder);
  return finder.found;
}

}  // namespace pthead
