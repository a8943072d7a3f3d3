#include "core/image/image_magic.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>

namespace flexi::image_detail {

std::string formatFromMagic(const uint8_t* b, size_t n) {
  auto starts = [&](const char* magic, size_t len, size_t at = 0) {
    return n >= at + len && std::memcmp(b + at, magic, len) == 0;
  };
  if (starts("\x89PNG\r\n\x1a\n", 8)) return "png";
  if (starts("\xff\xd8\xff", 3)) return "jpeg";
  if (starts("II*\0", 4) || starts("MM\0*", 4) || starts("II+\0", 4) || starts("MM\0+", 4)) return "tiff";
  if (starts("\x76\x2f\x31\x01", 4)) return "openexr";
  if (starts("RIFF", 4) && starts("WEBP", 4, 8)) return "webp";
  if (starts("GIF87a", 6) || starts("GIF89a", 6)) return "gif";
  if (starts("BM", 2)) return "bmp";
  if (starts("#?RADIANCE", 10) || starts("#?RGBE", 6)) return "hdr";
  if (starts("8BPS", 4)) return "psd";
  if (starts("DDS ", 4)) return "dds";
  if (starts("\0\0\0\x0cjP  \r\n\x87\n", 12) || starts("\xff\x4f\xff\x51", 4)) return "jpeg2000";
  if (starts("SDPX", 4) || starts("XPDS", 4)) return "dpx";
  if (starts("\x80\x2a\x5f\xd7", 4) || starts("\xd7\x5f\x2a\x80", 4)) return "cineon";
  if (starts("SIMPLE  =", 9)) return "fits";
  if (starts("FOR4", 4)) return "iff";
  if (starts("\x53\x80\xf6\x34", 4)) return "softimage";
  if (starts("DICM", 4, 128)) return "dicom";
  if (starts("ftyp", 4, 4)) {
    for (const char* brand : {"heic", "heix", "hevc", "hevx", "heim", "heis", "mif1", "msf1", "avif"})
      if (starts(brand, 4, 8)) return "heif";
  }
  if (n >= 3 && b[0] == 'P' && std::strchr("123456fF", b[1]) != nullptr && b[1] != '\0' &&
      std::isspace(static_cast<unsigned char>(b[2])))
    return "pnm";
  return "";
}

std::string lowerAscii(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string lowerExtension(const std::string& name) {
  const std::string file = std::filesystem::path(name).filename().string();
  const size_t dot = file.rfind('.');
  if (dot == std::string::npos || dot == 0 || dot + 1 == file.size()) return "";
  return lowerAscii(file.substr(dot + 1));
}

}  // namespace flexi::image_detail
