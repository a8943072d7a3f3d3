#include "core/image/image_io.h"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "core/common/module_loader.h"
#include "core/image/image_codec.h"
#include "core/image/image_magic.h"

namespace flexi {
namespace {

// The OpenImageIO module, opened by the first call that reads or encodes an image (image_codec.h):
// OpenImageIO is not mapped by a process that never touches an image. Loaded once; a failure is
// kept too (a module does not appear while the process runs) and returned by every call.
const Expected<const ImageCodec*>& codec() {
  static const Expected<const ImageCodec*> loaded = []() -> Expected<const ImageCodec*> {
    auto entry = loadModuleEntry(kImageCodecModule, kImageCodecEntry);
    if (!entry) return Status(entry.status().code(), "no image support: " + entry.status().message());
    const ImageCodec* c = reinterpret_cast<ImageCodecEntry>(*entry)(kImageCodecAbi);
    if (!c)
      return unimplemented(std::string("no image support: ") + kImageCodecModule +
                           " was built from another version of FlexiStickers (image codec ABI mismatch)");
    return c;
  }();
  return loaded;
}

// Messages start with the input's name (image_io.h).
Status named(const std::string& name, const Status& status) { return {status.code(), name + ": " + status.message()}; }

Status validateImage8(const Image8& image) {
  if (image.width <= 0 || image.height <= 0)
    return invalidArgument("cannot encode an empty image (" + std::to_string(image.width) + " x " +
                           std::to_string(image.height) + ")");
  const size_t expected = static_cast<size_t>(image.width) * static_cast<size_t>(image.height) * 4;
  if (image.rgba.size() != expected)
    return invalidArgument("image pixels: " + std::to_string(image.rgba.size()) + " bytes for " +
                           std::to_string(image.width) + " x " + std::to_string(image.height) + " RGBA (expected " +
                           std::to_string(expected) + ")");
  return Status::ok();
}

}  // namespace

Expected<ImageInfo> probeImage(const std::string& path, const ImageReadOptions& options) {
  const auto& c = codec();
  if (!c) return named(path, c.status());
  return (*c)->probe(path, options);
}

Expected<LinearImage> readImage(const std::string& path, const ImageReadOptions& options) {
  const auto& c = codec();
  if (!c) return named(path, c.status());
  return (*c)->read(path, options);
}

Expected<LinearImage> readImageFromMemory(std::span<const uint8_t> bytes, const std::string& name_for_errors,
                                          const ImageReadOptions& options) {
  const std::string name = name_for_errors.empty() ? "<memory>" : name_for_errors;
  const auto& c = codec();
  if (!c) return named(name, c.status());
  return (*c)->readFromMemory(bytes, name, options);
}

const char* toString(ImageFileFormat format) {
  switch (format) {
    case ImageFileFormat::kPng:
      return "png";
    case ImageFileFormat::kJpeg:
      return "jpeg";
  }
  return "unknown";
}

Expected<std::vector<uint8_t>> encodeImage(const Image8& image, const ImageWriteOptions& options) {
  FLEXI_RETURN_IF_ERROR(validateImage8(image));
  const bool png = options.format == ImageFileFormat::kPng;
  if (!png && (image.width > 65535 || image.height > 65535))
    return invalidArgument("JPEG images are at most 65535 pixels on a side, this one is " +
                           std::to_string(image.width) + " x " + std::to_string(image.height));
  if (png && (options.png_compression < 0 || options.png_compression > 9))
    return invalidArgument("png_compression must be in 0..9, got " + std::to_string(options.png_compression));
  if (!png && (options.jpeg_quality < 1 || options.jpeg_quality > 100))
    return invalidArgument("jpeg_quality must be in 1..100, got " + std::to_string(options.jpeg_quality));
  const auto& c = codec();
  if (!c) return c.status();
  return (*c)->encode(image, options);
}

Expected<ImageFileFormat> imageFormatFromPath(const std::string& path) {
  const std::string ext = image_detail::lowerExtension(path);
  if (ext == "png") return ImageFileFormat::kPng;
  if (ext == "jpg" || ext == "jpeg") return ImageFileFormat::kJpeg;
  return invalidArgument(path + ": cannot tell the output format from the extension" +
                         (ext.empty() ? std::string() : " '." + ext + "'") + " (use .png, .jpg or .jpeg)");
}

Status writeImage(const Image8& image, const std::string& path) {
  FLEXI_ASSIGN_OR_RETURN(const ImageFileFormat format, imageFormatFromPath(path));
  ImageWriteOptions options;
  options.format = format;
  FLEXI_ASSIGN_OR_RETURN(const std::vector<uint8_t> bytes, encodeImage(image, options));
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return ioError(path + ": cannot open for writing: " + std::strerror(errno));
  const size_t put = std::fwrite(bytes.data(), 1, bytes.size(), f);
  const int write_errno = errno;
  if (std::fclose(f) != 0 || put != bytes.size()) {
    const int err = put != bytes.size() ? write_errno : errno;
    return ioError(path + ": cannot write: " + std::strerror(err));
  }
  return Status::ok();
}

std::string imageFormatFromMagic(std::string_view bytes) {
  return image_detail::formatFromMagic(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
}

}  // namespace flexi
