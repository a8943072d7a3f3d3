#pragma once
// Telling an image format from its first bytes and a file name from its extension: shared by
// image_io.cpp (imageFormatFromMagic, imageFormatFromPath) and the OpenImageIO module
// (core/image/oiio/), which compiles this file in itself.

#include <cstddef>
#include <cstdint>
#include <string>

namespace flexi::image_detail {

/// The format the first `n` bytes at `b` announce, as OpenImageIO names it ("png", "jpeg", "tiff",
/// "openexr", "webp", "gif", "bmp", "hdr", "psd", "dds", "jpeg2000", "dpx", "cineon", "fits",
/// "iff", "softimage", "dicom", "heif", "pnm"), or "" when they match none. Formats without a
/// reliable magic number (TGA, RLA, ICO, SGI, camera raw) are left to the extension.
std::string formatFromMagic(const uint8_t* b, size_t n);

/// ASCII lower case.
std::string lowerAscii(std::string s);

/// The extension of the file name of `name`, lower case, without the dot; "" when there is none
/// (no dot, a leading dot only, or a trailing dot).
std::string lowerExtension(const std::string& name);

}  // namespace flexi::image_detail
