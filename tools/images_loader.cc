// LoadImagesModule (images_module.h): the module found beside the tool and
// loaded with dlopen on first use.
#include <dlfcn.h>

#include <filesystem>
#include <string>

#include "images_module.h"
#include "pthead/version.h"

namespace pthead::tools {
namespace {

using Entry = const ImagesModule* (*)();

Result<const ImagesModule*> Load() {
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) {
    return MakeError(ErrorCode::kNotFound,
                     "cannot find this program's own folder (/proc/self/exe: " + ec.message() +
                         "), where its images module is");
  }
  const std::filesystem::path path = self.parent_path() / PTHEAD_IMAGES_MODULE;
  const std::string again =
      "; reinstall pthead (its package installs the module with pthead-calibrate)";
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) {
    return MakeError(ErrorCode::kNotFound, std::string("images need pthead's images module, ") +
                                               "which did not load: " + dlerror() + again);
  }
  void* symbol = dlsym(handle, kImagesModuleEntry);
  if (symbol == nullptr) {
    return MakeError(ErrorCode::kNotFound, path.string() + " is not pthead's images module (no " +
                                               kImagesModuleEntry + ")" + again);
  }
  const ImagesModule* module = reinterpret_cast<Entry>(symbol)();
  if (module == nullptr || module->version != kImagesModuleVersion ||
      module->pthead_version != std::string(kVersion)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     path.string() + " is the images module of another pthead build (this is " +
                         kVersion + ")" + again);
  }
  return module;
}

}  // namespace

Result<const ImagesModule*> LoadImagesModule() {
  static const Result<const ImagesModule*> loaded = Load();
  return loaded;
}

}  // namespace pthead::tools
