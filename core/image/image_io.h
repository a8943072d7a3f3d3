#pragma once
// Reading photographs and textures into LinearImage, and encoding Image8 (the atlas, previews) as
// PNG or JPEG, through OpenImageIO. OpenImageIO lives in a module of its own,
// lib/flexistickers/libflexi_image_oiio.so (core/image/image_codec.h), opened by the first call
// that reads or encodes: a process that never does (`flexistickers --help`, `map`) does not map
// OpenImageIO and the ~250 libraries it brings. toString, imageFormatFromPath and
// imageFormatFromMagic never open it.
//
// Formats read: every format this OpenImageIO build has a reader for (PNG, JPEG, TIFF, OpenEXR,
// WebP, BMP, GIF, Radiance HDR, TGA, PSD, PNM, DPX, JPEG 2000, HEIF, camera raw, ...), except
// video and volume readers (ffmpeg, OpenVDB). Only the first subimage and its full-resolution
// level are read; of an OpenEXR file, its data window.
//
// Which reader. The content decides: the first bytes are matched against the magic numbers of the
// common formats, and the name's extension is used only when the content has none (TGA, RLA, ...)
// or is a container the extension narrows (a TIFF-based camera raw). A file is never handed to
// every reader in turn. Files and bytes in memory follow exactly the same rules.
//
// Decoding to LinearImage (see image.h):
//   - 8- and 16-bit (any integer) data is sRGB-encoded unless the file says it is linear
//     (OpenImageIO's "oiio:ColorSpace" linear, scene_linear, lin_srgb, lin_rec709, ACEScg, ...);
//     a PNG gAMA chunk without sRGB chunk is honoured as a pure power law. Colour primaries and ICC
//     profiles are not converted.
//   - float and half data (OpenEXR, HDR, float TIFF) is linear light; every channel is clamped to
//     [0, 1] (highlights above 1 are lost; negative values become 0).
//   - channels: 1 = gray (copied to R, G, B), 2 = gray + alpha, 3 = RGB (alpha 1), 4 = RGBA; of
//     more than 4, the first 4 are R, G, B, A (OpenImageIO orders EXR channels R, G, B, A first).
//   - alpha: colour is premultiplied by alpha in linear light. Files whose colour is already
//     associated with alpha (OpenEXR, associated-alpha TIFF, WebP as OpenImageIO decodes it) are
//     un-premultiplied before the sRGB decode when integer, and for float data the colour is
//     clamped to [0, alpha].
//   - orientation: with apply_orientation, the EXIF / TIFF Orientation tag (1 to 8) is applied so
//     that row 0 is the displayed top; a tag outside 1..8 is ignored.
// Pixels are converted in strips of rows straight from the reader's native layout, so the peak
// memory of a read is the LinearImage plus about 1 MiB (plus whatever the reader itself keeps:
// OpenImageIO's WebP, GIF and interlaced-PNG readers hold the whole 8-bit image). The LinearImage
// is allocated once the first strip has decoded, so data cut short there costs no more.
//
// Errors (each message starts with the path or name_for_errors):
//   - kIoError: the file does not exist or cannot be read (message has the system's reason);
//   - kParseError: empty input, content no reader recognises, corrupt or truncated data (also
//     when the decoder only warns and would return partial pixels, as libjpeg does for a cut-off
//     JPEG), a header that claims a zero-sized image, or more pixels than the data of a PNG
//     (deflate expands at most 1032 times) or a Huffman-coded JPEG (a bit per MCU at least) can
//     hold, checked before OpenImageIO opens the data;
//   - kResourceExhausted: the claimed width x height exceeds ImageReadOptions::max_pixels. For
//     PNG, JPEG, WebP and GIF the claim is read from the header bytes before OpenImageIO opens the
//     data (its JPEG, WebP and GIF readers allocate or decode at open); for other formats it is
//     checked on the header OpenImageIO reads at open (TIFF, OpenEXR, BMP, TGA, ... allocate no
//     pixels there; HEIF and camera-raw libraries decode during open, under their own limits);
//   - kUnimplemented: volume (deep z) images, video files; and every read, probe and encode when
//     the image module cannot be loaded ("no image support: libflexi_image_oiio.so not found
//     (looked in ...)", or the dynamic loader's reason: core/common/module_loader.h).
//
// Thread safety: every function may be called from several threads at once (no shared mutable
// state; OpenImageIO's per-thread error message is read and cleared by each call).

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/image/image.h"

namespace flexi {

struct ImageReadOptions {
  // Decompression-bomb guard: refuse images whose header claims more than this many pixels
  // (width * height), checked before any pixel memory is allocated (kResourceExhausted).
  int64_t max_pixels = int64_t{1} << 28;
  // Honour the EXIF / TIFF Orientation tag (rotate / flip so that row 0 is the displayed top).
  bool apply_orientation = true;
};

/// What a header says.
struct ImageInfo {
  int width = 0, height = 0;  // as stored (before orientation: 5..8 swap them when applied)
  int channels = 0;           // channels in the file (readImage keeps the first 4, see above)
  std::string format;         // OpenImageIO's format name: "png", "jpeg", "tiff", "openexr", "webp", ...
  int orientation = 1;        // EXIF / TIFF Orientation, 1..8 (1 when absent or out of range)
};

/// Reads the header of the image at `path`. The max_pixels guard of `options` applies (some
/// readers allocate at open); apply_orientation is ignored. OpenImageIO's WebP and GIF readers
/// decode the first frame to learn the header, so probing those costs a decode.
Expected<ImageInfo> probeImage(const std::string& path, const ImageReadOptions& options = {});

/// Reads and decodes the image at `path` (see the file comment for the conversion and errors).
Expected<LinearImage> readImage(const std::string& path, const ImageReadOptions& options = {});

/// Same, from bytes in memory (an upload). `name_for_errors` names the input in messages and its
/// extension, if any, is the fallback when the content has no magic number. The bytes are read in
/// place through an OpenImageIO memory proxy (IOMemReader); the readers that cannot take one in
/// OpenImageIO 2.4 (HEIF, camera raw, ICO, SGI, FITS, Cineon, Softimage, DICOM, Z-file) get them
/// through a private temporary file instead (mkstemps in the temp directory, mode 0600, removed
/// before returning; its path never appears in messages). Gives the same result as readImage on a
/// file holding these bytes under that name. The bytes must stay valid during the call only.
Expected<LinearImage> readImageFromMemory(std::span<const uint8_t> bytes, const std::string& name_for_errors,
                                          const ImageReadOptions& options = {});

enum class ImageFileFormat { kPng, kJpeg };

/// "png" / "jpeg".
const char* toString(ImageFileFormat format);

struct ImageWriteOptions {
  ImageFileFormat format = ImageFileFormat::kPng;  // PNG keeps alpha; JPEG drops it
  int jpeg_quality = 92;                           // JPEG quality, 1 (smallest) .. 100 (best)
  int png_compression = 6;  // zlib level, 0 (fastest) .. 9 (smallest); 1 is ~3x faster than 6 for ~7% more bytes
  // PNG for speed (the server's frames, where encoding is latency): every row through the "Sub"
  // filter and deflate's run-length strategy (Z_RLE) instead of unfiltered rows through its full
  // match search; the atlas's flat regions become runs of zeros (the demo's 1024² atlas: 2.7x
  // faster, 9% more bytes). Z_RLE finds no longer repeats: a smooth gradient comes out several
  // times larger than by default. png_compression still applies.
  bool png_fast = false;
};

/// Encodes `image` in memory. PNG: 8-bit RGBA with straight alpha exactly as stored, and an sRGB
/// chunk. JPEG: the RGB channels as stored (alpha is discarded, colour is not composited over
/// anything), baseline, 4:2:0 chroma subsampling, sRGB. Errors: kInvalidArgument for an empty
/// image, a pixel vector of the wrong size, a JPEG larger than 65535 on a side or a quality
/// outside 1..100, a png_compression outside 0..9; kIoError if the encoder fails.
Expected<std::vector<uint8_t>> encodeImage(const Image8& image, const ImageWriteOptions& options = {});

/// Encodes `image` in the format named by the extension of `path` (imageFormatFromPath; JPEG at the
/// default quality) and writes it to `path` (kIoError naming the path when it cannot be written).
Status writeImage(const Image8& image, const std::string& path);

/// kPng for ".png", kJpeg for ".jpg" / ".jpeg" (case-insensitive); kInvalidArgument otherwise.
Expected<ImageFileFormat> imageFormatFromPath(const std::string& path);

/// The image format the first bytes announce, as OpenImageIO names it ("png", "jpeg", "tiff",
/// "webp", "gif", "bmp", "openexr", ...), or "" when they match no magic number the readers know
/// (what the readers use before trying the name's extension).
std::string imageFormatFromMagic(std::string_view bytes);

}  // namespace flexi
