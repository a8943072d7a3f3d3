#pragma once
// A texture image already encoded as a PNG or JPEG file, as exporters embed or write it.

#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace flexi {

struct EncodedImage {
  std::vector<uint8_t> bytes;  // the complete file contents
  std::string mime_type;       // "image/png" or "image/jpeg"
};

/// OK when `image` has bytes, a supported MIME type and bytes that start with that format's
/// signature (PNG: 89 50 4E 47 0D 0A 1A 0A; JPEG: FF D8 FF), so a viewer will not reject the
/// file for a mismatched type. Otherwise kInvalidArgument naming the problem. The image is not
/// decoded.
Status checkEncodedImage(const EncodedImage& image);

/// File extension for the MIME type, without the dot: "png" or "jpg" ("" when unsupported).
const char* imageFileExtension(const EncodedImage& image);

}  // namespace flexi
