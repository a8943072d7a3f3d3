#include "core/export/encoded_image.h"

#include <algorithm>
#include <array>

namespace flexi {

namespace {
constexpr std::array<uint8_t, 8> kPngSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
constexpr std::array<uint8_t, 3> kJpegSignature = {0xFF, 0xD8, 0xFF};

template <size_t N>
bool startsWith(const std::vector<uint8_t>& bytes, const std::array<uint8_t, N>& signature) {
  return bytes.size() >= N && std::equal(signature.begin(), signature.end(), bytes.begin());
}
}  // namespace

Status checkEncodedImage(const EncodedImage& image) {
  const bool png = image.mime_type == "image/png", jpeg = image.mime_type == "image/jpeg";
  if (!png && !jpeg)
    return invalidArgument("texture MIME type '" + image.mime_type +
                           "' is not supported (use image/png or image/jpeg)");
  if (image.bytes.empty()) return invalidArgument("texture image is empty (no bytes)");
  if (png && !startsWith(image.bytes, kPngSignature))
    return invalidArgument("texture bytes do not start with the PNG signature but the MIME type is image/png");
  if (jpeg && !startsWith(image.bytes, kJpegSignature))
    return invalidArgument(
        "texture bytes do not start with the JPEG signature (FF D8 FF) but the MIME type is image/jpeg");
  return Status::ok();
}

const char* imageFileExtension(const EncodedImage& image) {
  if (image.mime_type == "image/png") return "png";
  if (image.mime_type == "image/jpeg") return "jpg";
  return "";
}

}  // namespace flexi
