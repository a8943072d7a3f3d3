#pragma once
// Loading the project's own optional shared modules (the image codec on OpenImageIO, the EGL render
// backend) on first use, so that a command that needs neither does not pay for them: OpenImageIO
// alone brings ~250 shared libraries (OpenCV, FFmpeg, GDAL, Poppler, HDF5, OpenVDB, ...) whose
// loading and initialisers took 0.4 s of every `flexistickers` run (README, "Libraries, and why").
//
// Where a module is looked for, in order (the first directory holding the file wins):
//   1. $FLEXI_MODULE_DIR when it is set and not empty, and then only there (tests, relocated trees);
//   2. next to the running executable (/proc/self/exe) as installed: <bindir>/<the relative path
//      from the install's bindir to its lib/flexistickers>, e.g. /usr/bin/../lib/flexistickers;
//   3. the build tree: <exe dir>/lib/flexistickers (the executable at the build root) and
//      <exe dir>/../lib/flexistickers (tests/ and bench/ executables).
// Nothing is looked up on LD_LIBRARY_PATH or the system paths: a module always comes with the
// executable it was built with.
//
// A module is opened with RTLD_NOW | RTLD_LOCAL (every symbol resolved at once, none exported to
// the process) and never closed: objects it made (a renderer, its vtable) may outlive any caller.
//
// Thread safety: may be called from several threads at once (dlopen is); callers cache the result.

#include <string>
#include <vector>

#include "core/common/status.h"

namespace flexi {

/// The directories searched for modules, in order (see above).
std::vector<std::string> moduleSearchPath();

/// Opens the module `file_name` (e.g. "libflexi_image_oiio.so") from the first directory of
/// moduleSearchPath() that holds it and returns the address of its C symbol `entry`. Errors:
/// kUnimplemented naming the file and every directory looked in when none holds it, or with the
/// dynamic loader's message when it is there but cannot be loaded (a library it needs is missing)
/// or lacks `entry`.
Expected<void*> loadModuleEntry(const std::string& file_name, const char* entry);

}  // namespace flexi
