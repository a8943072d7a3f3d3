#pragma once
// The interface between image_io.cpp and the module that does the work on OpenImageIO
// (core/image/oiio/, built as lib/flexistickers/libflexi_image_oiio.so). image_io.h is the
// public API: callers never see this. The module is opened by the first call that needs it
// (core/common/module_loader.h), so that the executable does not map OpenImageIO and the ~250
// libraries it brings until an image is read or encoded.
//
// The module is built from this tree with the executable, by the same compiler, so the interface
// passes C++ types (std::string, Expected, LinearImage) as they are; kImageCodecAbi changes with
// any change of this file or of the types it passes, and a module of another ABI is refused.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/image/image.h"
#include "core/image/image_io.h"

namespace flexi {

/// What the module implements: image_io.h's functions of the same names, with the same contracts.
/// encode() gets an image and options that encodeImage has already validated. Stateless: every
/// function may be called from several threads at once.
class ImageCodec {
 public:
  virtual Expected<ImageInfo> probe(const std::string& path, const ImageReadOptions& options) const = 0;
  virtual Expected<LinearImage> read(const std::string& path, const ImageReadOptions& options) const = 0;
  virtual Expected<LinearImage> readFromMemory(std::span<const uint8_t> bytes, const std::string& name,
                                               const ImageReadOptions& options) const = 0;
  virtual Expected<std::vector<uint8_t>> encode(const Image8& image, const ImageWriteOptions& options) const = 0;

 protected:
  ~ImageCodec() = default;  // the module's codec is a static object: never deleted through this
};

inline constexpr int kImageCodecAbi = 2;  // 2: ImageWriteOptions::png_fast
inline constexpr const char* kImageCodecModule = "libflexi_image_oiio.so";
/// extern "C" const ImageCodec* flexi_image_codec(int abi): the codec, or null when `abi` is not
/// the module's kImageCodecAbi.
inline constexpr const char* kImageCodecEntry = "flexi_image_codec";
using ImageCodecEntry = const ImageCodec* (*)(int abi);

}  // namespace flexi
