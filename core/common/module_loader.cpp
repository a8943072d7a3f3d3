#include "core/common/module_loader.h"

#include <dlfcn.h>
#include <sys/stat.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

// The install's lib/flexistickers relative to its bindir (core/CMakeLists.txt sets it from
// GNUInstallDirs).
#ifndef FLEXI_MODULEDIR_FROM_BINDIR
#define FLEXI_MODULEDIR_FROM_BINDIR "../lib/flexistickers"
#endif

namespace flexi {

std::vector<std::string> moduleSearchPath() {
  namespace fs = std::filesystem;
  if (const char* dir = ::secure_getenv("FLEXI_MODULE_DIR"); dir && *dir) return {dir};
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return {};
  const fs::path bin = exe.parent_path();
  std::vector<std::string> dirs;
  for (const fs::path& d :
       {bin / FLEXI_MODULEDIR_FROM_BINDIR, bin / "lib" / "flexistickers", bin / ".." / "lib" / "flexistickers"}) {
    const std::string s = d.lexically_normal().string();
    bool seen = false;
    for (const std::string& e : dirs) seen |= e == s;
    if (!seen) dirs.push_back(s);
  }
  return dirs;
}

Expected<void*> loadModuleEntry(const std::string& file_name, const char* entry) {
  const std::vector<std::string> dirs = moduleSearchPath();
  for (const std::string& dir : dirs) {
    const std::string path = dir + "/" + file_name;
    struct stat st;
    if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) continue;
    void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
      const char* why = ::dlerror();
      return unimplemented("cannot load " + path + ": " + (why ? why : "unknown dynamic loader error"));
    }
    ::dlerror();
    void* symbol = ::dlsym(handle, entry);
    if (!symbol) {
      const char* why = ::dlerror();
      return unimplemented(path + " is not a FlexiStickers module of this version (" +
                           (why ? std::string(why) : "no " + std::string(entry)) + ")");
    }
    return symbol;  // the handle stays open for the life of the process (see the header)
  }
  std::string looked;
  for (const std::string& dir : dirs) looked += (looked.empty() ? "" : ", ") + dir;
  return unimplemented(file_name + " not found (looked in " + (looked.empty() ? "no directory" : looked) +
                       "; it is installed in lib/flexistickers beside bin/, or set FLEXI_MODULE_DIR)");
}

}  // namespace flexi
