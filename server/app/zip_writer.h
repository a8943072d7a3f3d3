#pragma once
// A ZIP archive in memory (PKWARE APPNOTE 2.0: each entry deflated by zlib, with its CRC-32), for
// the OBJ download (model.obj + model.mtl + model.png in one file). No ZIP64: up to 65,535
// entries and 4 GiB in all.

#include <span>
#include <string>
#include <string_view>

#include "core/common/status.h"

namespace flexi::server {

struct ZipEntry {
  std::string name;       // path inside the archive, '/' separated, no leading '/'
  std::string_view data;  // the file's bytes
};

/// Errors: an empty or absolute or ".." name, more than 65,535 entries or 4 GiB (kResourceExhausted).
Expected<std::string> writeZip(std::span<const ZipEntry> entries);

}  // namespace flexi::server
