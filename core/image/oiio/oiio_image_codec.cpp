// libflexi_image_oiio.so: image_io.h's reading and encoding on OpenImageIO, loaded by image_io.cpp
// on first use (core/image/image_codec.h). The contracts are image_io.h's.
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <new>
#include <optional>
#include <set>
#include <unordered_map>
#include <utility>

#include "core/image/image_codec.h"
#include "core/image/image_io.h"
#include "core/image/image_magic.h"

namespace flexi {
namespace {

using image_detail::formatFromMagic;
using image_detail::lowerAscii;
using image_detail::lowerExtension;

// ---------------------------------------------------------------------------------------------
// Bytes of the input (a file descriptor or a span), read at offsets: the magic number and the
// header dimensions are taken from here before OpenImageIO sees the data.

class ByteSource {
 public:
  explicit ByteSource(std::span<const uint8_t> memory) : memory_(memory), size_(memory.size()) {}
  ByteSource(int fd, uint64_t size) : fd_(fd), size_(size) {}

  uint64_t size() const { return size_; }
  /// Copies up to n bytes at `offset` into dst; returns how many were copied.
  size_t read(uint64_t offset, void* dst, size_t n) const {
    if (offset >= size_) return 0;
    n = static_cast<size_t>(std::min<uint64_t>(n, size_ - offset));
    if (fd_ < 0) {
      std::memcpy(dst, memory_.data() + offset, n);
      return n;
    }
    size_t done = 0;
    while (done < n) {
      const ssize_t got = ::pread(fd_, static_cast<char*>(dst) + done, n - done, static_cast<off_t>(offset + done));
      if (got < 0 && errno == EINTR) continue;
      if (got <= 0) break;
      done += static_cast<size_t>(got);
    }
    return done;
  }

 private:
  std::span<const uint8_t> memory_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

class FileDescriptor {
 public:
  explicit FileDescriptor(int fd) : fd_(fd) {}
  FileDescriptor(const FileDescriptor&) = delete;
  FileDescriptor& operator=(const FileDescriptor&) = delete;
  ~FileDescriptor() {
    if (fd_ >= 0) ::close(fd_);
  }
  int get() const { return fd_; }

 private:
  int fd_;
};

// A private temporary file holding in-memory bytes for the readers that cannot take a memory
// proxy; removed when this goes out of scope.
class TempFile {
 public:
  TempFile() = default;
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  ~TempFile() {
    if (!path_.empty()) ::unlink(path_.c_str());
  }
  const std::string& path() const { return path_; }

  Status create(std::span<const uint8_t> bytes, const std::string& extension, const std::string& name) {
    std::error_code ec;
    std::filesystem::path dir = std::filesystem::temp_directory_path(ec);
    if (ec) dir = "/tmp";
    std::string templ = (dir / "flexi_image_XXXXXX").string() + "." + extension;
    const int fd = ::mkstemps(templ.data(), static_cast<int>(extension.size() + 1));  // mode 0600
    if (fd < 0) return ioError(name + ": cannot create a temporary file: " + std::strerror(errno));
    path_ = templ;
    FileDescriptor closer(fd);
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t put = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (put < 0 && errno == EINTR) continue;
      if (put <= 0) return ioError(name + ": cannot write a temporary file: " + std::strerror(errno));
      done += static_cast<size_t>(put);
    }
    return Status::ok();
  }

 private:
  std::string path_;
};

// ---------------------------------------------------------------------------------------------
// Choosing the reader.

// Readers we never use: they read video, volumes or devices, not photographs.
bool excludedFormat(const std::string& format) {
  return format == "ffmpeg" || format == "openvdb" || format == "null" || format == "term" || format == "socket";
}

struct FormatTables {
  std::set<std::string> readable;                                // OpenImageIO formats with a reader
  std::unordered_map<std::string, std::string> by_extension;     // "jpg" -> "jpeg"
  std::unordered_map<std::string, std::string> first_extension;  // "jpeg" -> "jpg" (temp files)
};

const FormatTables& formatTables() {
  static const FormatTables* tables = [] {
    auto* t = new FormatTables;
    for (const std::string& f : OIIO::Strutil::splits(OIIO::get_string_attribute("input_format_list"), ","))
      if (!excludedFormat(f)) t->readable.insert(f);
    for (const auto& [format, extensions] : OIIO::get_extension_map()) {
      if (!t->readable.count(format)) continue;
      for (const std::string& e : extensions) t->by_extension.emplace(lowerAscii(e), format);
      if (!extensions.empty()) t->first_extension.emplace(format, extensions.front());
    }
    return t;
  }();
  return *tables;
}

const char* displayName(const std::string& format) {
  static const std::unordered_map<std::string, const char*> kNames = {
      {"png", "PNG"},   {"jpeg", "JPEG"}, {"tiff", "TIFF"},         {"openexr", "OpenEXR"}, {"webp", "WebP"},
      {"gif", "GIF"},   {"bmp", "BMP"},   {"hdr", "HDR"},           {"heif", "HEIF"},       {"psd", "PSD"},
      {"targa", "TGA"}, {"dds", "DDS"},   {"jpeg2000", "JPEG 2000"}};
  const auto it = kNames.find(format);
  return it == kNames.end() ? format.c_str() : it->second;
}

// Picks the reader: content first, the extension where the content has no magic number or is a
// TIFF container that the extension says is a camera raw file.
Expected<std::string> chooseFormat(const std::string& name, const uint8_t* head, size_t n) {
  const FormatTables& tables = formatTables();
  const std::string magic = formatFromMagic(head, n);
  const std::string ext = lowerExtension(name);
  std::string by_ext;
  if (!ext.empty()) {
    const auto it = tables.by_extension.find(ext);
    if (it != tables.by_extension.end()) by_ext = it->second;
  }
  std::string format = magic.empty() || (magic == "tiff" && by_ext == "raw") ? by_ext : magic;
  if (format.empty()) {
    if (magic.empty() && !ext.empty() && !tables.by_extension.count(ext)) {
      // Distinguish "a video" from "garbage" for a clearer message.
      for (const auto& [f, exts] : OIIO::get_extension_map())
        if (excludedFormat(f) && std::find(exts.begin(), exts.end(), ext) != exts.end())
          return unimplemented(name + ": ." + ext + " files (" + f + ") are not read as images");
    }
    return parseError(name + ": not an image in a format OpenImageIO reads (unrecognised content" +
                      (ext.empty() ? std::string(")") : ", extension '." + ext + "')"));
  }
  if (!tables.readable.count(format))
    return unimplemented(name + ": looks like " + displayName(format) +
                         ", which this OpenImageIO build has no reader for");
  return format;
}

// ---------------------------------------------------------------------------------------------
// Header dimensions read from the bytes, for the readers that allocate or decode at open.

uint32_t be32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
}
uint32_t be16(const uint8_t* p) { return (uint32_t{p[0]} << 8) | p[1]; }
uint32_t le16(const uint8_t* p) { return uint32_t{p[0]} | (uint32_t{p[1]} << 8); }
uint32_t le24(const uint8_t* p) { return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16); }

struct ClaimedSize {
  int64_t width = 0, height = 0;
  // JPEG only: the start-of-frame marker (0xc0..0xcf) and the largest sampling factors, which
  // give the MCU size.
  uint8_t sof_marker = 0;
  int h_max = 1, v_max = 1;
};

std::optional<ClaimedSize> jpegClaimedSize(const ByteSource& src) {
  // Walk the marker segments from SOI to the first start-of-frame (SOF0..SOF15 except DHT, JPG,
  // DAC). Entropy-coded data only starts after SOS, which must come after the frame header.
  uint64_t pos = 2;
  for (int segments = 0; segments < 100000; ++segments) {
    uint8_t m[2];
    if (src.read(pos, m, 2) != 2 || m[0] != 0xff) return std::nullopt;
    if (m[1] == 0xff) {  // fill byte
      ++pos;
      continue;
    }
    const uint8_t marker = m[1];
    pos += 2;
    if (marker == 0x01 || (marker >= 0xd0 && marker <= 0xd8)) continue;  // no length
    if (marker == 0xd9 || marker == 0xda) return std::nullopt;           // EOI / SOS before a frame
    uint8_t seg[7];
    if (src.read(pos, seg, 2) != 2) return std::nullopt;
    const uint32_t length = be16(seg);
    if (length < 2) return std::nullopt;
    const bool sof = marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 && marker != 0xc8 && marker != 0xcc;
    if (sof) {
      if (src.read(pos, seg, 7) != 7) return std::nullopt;
      ClaimedSize claimed{be16(seg + 5), be16(seg + 3), marker};
      // Nf, then (id, sampling HV, table) per component; factors outside 1..4 are libjpeg's to refuse.
      uint8_t nf = 0, component[3];
      src.read(pos + 7, &nf, 1);
      for (int c = 0; c < nf && src.read(pos + 8 + 3 * static_cast<uint64_t>(c), component, 3) == 3; ++c) {
        claimed.h_max = std::max(claimed.h_max, std::clamp(component[1] >> 4, 1, 4));
        claimed.v_max = std::max(claimed.v_max, std::clamp(component[1] & 15, 1, 4));
      }
      return claimed;
    }
    pos += length;
  }
  return std::nullopt;
}

std::optional<ClaimedSize> claimedSize(const std::string& format, const ByteSource& src) {
  uint8_t h[32] = {};
  const size_t n = src.read(0, h, sizeof h);
  if (format == "png") {
    if (n < 24 || std::memcmp(h + 12, "IHDR", 4) != 0) return std::nullopt;
    return ClaimedSize{be32(h + 16), be32(h + 20)};
  }
  if (format == "gif") {
    if (n < 10) return std::nullopt;
    return ClaimedSize{le16(h + 6), le16(h + 8)};
  }
  if (format == "webp") {
    if (n < 30) return std::nullopt;
    if (std::memcmp(h + 12, "VP8X", 4) == 0) return ClaimedSize{le24(h + 24) + 1, le24(h + 27) + 1};
    if (std::memcmp(h + 12, "VP8L", 4) == 0 && h[20] == 0x2f) {
      const uint32_t bits =
          uint32_t{h[21]} | (uint32_t{h[22]} << 8) | (uint32_t{h[23]} << 16) | (uint32_t{h[24]} << 24);
      return ClaimedSize{(bits & 0x3fff) + 1, ((bits >> 14) & 0x3fff) + 1};
    }
    if (std::memcmp(h + 12, "VP8 ", 4) == 0 && h[23] == 0x9d && h[24] == 0x01 && h[25] == 0x2a)
      return ClaimedSize{le16(h + 26) & 0x3fff, le16(h + 28) & 0x3fff};
    return std::nullopt;
  }
  if (format == "jpeg") return jpegClaimedSize(src);
  return std::nullopt;
}

// The claimed pixels of a PNG or Huffman-coded JPEG must fit the bytes of the file: a header
// copied onto a few bytes of data otherwise costs the whole decoded image (16384 x 16384 RGBA from
// a 74-byte PNG: 2.2 GB zero-filled and 1.4 s before libpng finds the data missing).
//   - PNG: the rows (a filter byte and the packed samples each) are deflate-compressed into the
//     IDAT chunks, and deflate expands at most 1032 times (a 258-byte match coded in 2 bits).
//   - JPEG with Huffman coding (SOF0..3, 5..7): every MCU codes at least one block and every block
//     at least one bit (its DC difference). Arithmetic coding has no such floor; max_pixels alone
//     bounds it, as it does the other formats.
// Interlacing, palettes and chroma subsampling only add bytes, so the bounds are lower bounds.
Status checkBacking(const std::string& name, const std::string& format, const ByteSource& src,
                    const ClaimedSize& claimed) {
  const long double w = static_cast<long double>(claimed.width), h = static_cast<long double>(claimed.height);
  long double need = 0;  // the fewest bytes that can hold the claimed pixels
  uint64_t have = 0;
  const char* what = "";
  if (format == "png") {
    uint8_t ihdr[29];
    if (src.read(0, ihdr, sizeof ihdr) != sizeof ihdr) return Status::ok();  // libpng reports it
    static constexpr int kChannels[7] = {1, 0, 3, 1, 2, 0, 4};               // by colour type
    const int depth = ihdr[24], colour = ihdr[25];
    if (colour > 6 || kChannels[colour] == 0 || depth == 0 || depth > 16) return Status::ok();
    const long double raw = h * (1 + std::ceil(w * kChannels[colour] * depth / 8));
    need = std::ceil(raw / 1032);
    what = "PNG image data (IDAT)";
    // Sum the IDAT chunks (a cut file counts what is there), stopping once they are enough.
    for (uint64_t pos = 8; pos + 8 <= src.size() && static_cast<long double>(have) < need;) {
      uint8_t chunk[8];
      if (src.read(pos, chunk, 8) != 8) break;
      const uint64_t length = be32(chunk);
      if (std::memcmp(chunk + 4, "IDAT", 4) == 0) have += std::min(length, src.size() - pos - 8);
      if (std::memcmp(chunk + 4, "IEND", 4) == 0) break;
      pos += 12 + length;
    }
  } else if (format == "jpeg" && claimed.sof_marker <= 0xc7) {
    need = std::ceil(std::ceil(w / (8 * claimed.h_max)) * std::ceil(h / (8 * claimed.v_max)) / 8);
    have = src.size();
    what = "JPEG data";
  } else {
    return Status::ok();
  }
  if (static_cast<long double>(have) >= need) return Status::ok();
  return parseError(name + ": the header claims " + std::to_string(claimed.width) + " x " +
                    std::to_string(claimed.height) + " pixels, which need at least " +
                    std::to_string(static_cast<uint64_t>(need)) + " bytes of " + what + ", but the file has " +
                    std::to_string(have));
}

Status checkSize(const std::string& name, int64_t width, int64_t height, int64_t max_pixels) {
  if (width <= 0 || height <= 0)
    return parseError(name + ": the header claims a zero-sized image (" + std::to_string(width) + " x " +
                      std::to_string(height) + ")");
  const int64_t pixels = width * height;  // both < 2^32: no overflow
  if (pixels > max_pixels)
    return resourceExhausted(name + ": the image is " + std::to_string(width) + " x " + std::to_string(height) + " = " +
                             std::to_string(pixels) + " pixels, more than the limit of " + std::to_string(max_pixels) +
                             " (ImageReadOptions::max_pixels)");
  return Status::ok();
}

// ---------------------------------------------------------------------------------------------
// Opening.

// Every error OpenImageIO has for this thread (the reader's and the global one, which is cleared
// too), on one line, with the temporary file's path replaced by the input's name.
std::string takeErrors(const OIIO::ImageInput* in, const std::string& stand_in, const std::string& name) {
  std::string msg = in ? in->geterror() : std::string();
  const std::string global = OIIO::geterror();
  if (!global.empty() && msg.find(global) == std::string::npos) msg += (msg.empty() ? "" : "; ") + global;
  if (!stand_in.empty())
    for (size_t at = msg.find(stand_in); at != std::string::npos; at = msg.find(stand_in, at + name.size()))
      msg.replace(at, stand_in.size(), name);
  for (char& c : msg)
    if (c == '\n') c = ' ';
  while (!msg.empty() && msg.back() == ' ') msg.pop_back();
  return msg.empty() ? "no details from OpenImageIO" : msg;
}

// An image opened by OpenImageIO. Members are destroyed in reverse order: the reader first, then
// the memory proxy and the temporary file it reads.
struct OpenImage {
  std::string name;      // for messages
  std::string stand_in;  // the name OpenImageIO was given when it is not `name` (temp file, proxy)
  std::string format;
  TempFile temp;
  std::unique_ptr<OIIO::Filesystem::IOMemReader> proxy;
  std::unique_ptr<OIIO::ImageInput> in;
  OIIO::ImageSpec spec;

  ~OpenImage() {
    if (in) in->close();
    in.reset();
    OIIO::geterror();  // leave nothing behind in this thread's error message
  }
  std::string errors() const { return takeErrors(in.get(), stand_in, name); }
};

std::string extensionFor(const std::string& format) {
  const auto it = formatTables().first_extension.find(format);
  return it == formatTables().first_extension.end() ? format : it->second;
}

// The image at `path` (memory empty) or in `memory`, opened, with its header checked.
Expected<std::unique_ptr<OpenImage>> openImage(const std::string& name, const std::string* path,
                                               std::span<const uint8_t> memory, const ImageReadOptions& options) {
  OIIO::geterror();  // start from a clean per-thread error message
  auto image = std::make_unique<OpenImage>();
  image->name = name;
  std::optional<FileDescriptor> fd;
  std::optional<ByteSource> src;
  if (path) {
    const int raw_fd = ::open(path->c_str(), O_RDONLY | O_CLOEXEC);
    if (raw_fd < 0) return ioError(name + ": cannot open: " + std::strerror(errno));
    fd.emplace(raw_fd);
    struct stat st;
    if (::fstat(raw_fd, &st) != 0) return ioError(name + ": cannot stat: " + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) return ioError(name + ": is a directory");
    if (!S_ISREG(st.st_mode)) return ioError(name + ": not a regular file");
    src.emplace(raw_fd, static_cast<uint64_t>(st.st_size));
  } else {
    src.emplace(memory);
  }
  if (src->size() == 0) return parseError(name + ": empty " + (path ? "file" : "input"));

  uint8_t head[256] = {};
  const size_t head_size = src->read(0, head, sizeof head);
  if (path && head_size == 0) return ioError(name + ": cannot read: " + std::strerror(errno));
  FLEXI_ASSIGN_OR_RETURN(image->format, chooseFormat(name, head, head_size));
  const std::string& format = image->format;

  if (const std::optional<ClaimedSize> claimed = claimedSize(format, *src)) {
    FLEXI_RETURN_IF_ERROR(checkSize(name, claimed->width, claimed->height, options.max_pixels));
    FLEXI_RETURN_IF_ERROR(checkBacking(name, format, *src, *claimed));
  }

  image->in = OIIO::ImageInput::create(format);
  if (!image->in)
    return unimplemented(name + ": OpenImageIO has no " + displayName(format) +
                         " reader: " + takeErrors(nullptr, "", name));
  std::string open_name;
  if (path) {
    open_name = *path;
  } else if (image->in->supports("ioproxy")) {
    // A name that cannot exist on disk, so that a reader never opens a file in its place.
    open_name = "/nonexistent/flexi-memory-input." + extensionFor(format);
    image->stand_in = open_name;
    image->proxy = std::make_unique<OIIO::Filesystem::IOMemReader>(memory.data(), memory.size());
    image->in->set_ioproxy(image->proxy.get());
  } else {
    FLEXI_RETURN_IF_ERROR(image->temp.create(memory, extensionFor(format), name));
    open_name = image->temp.path();
    image->stand_in = open_name;
  }
  fd.reset();  // OpenImageIO opens the file itself

  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);  // we premultiply ourselves, in linear light
  if (!image->in->open(open_name, image->spec, config)) {
    const std::string why = image->errors();
    image->in.reset();
    return parseError(name + ": corrupt or unsupported " + displayName(format) + " data (" + why + ")");
  }
  const OIIO::ImageSpec& spec = image->spec;
  FLEXI_RETURN_IF_ERROR(checkSize(name, spec.width, spec.height, options.max_pixels));
  if (spec.depth > 1)
    return unimplemented(name + ": volume images (depth " + std::to_string(spec.depth) + ") are not read");
  if (spec.nchannels < 1) return parseError(name + ": the image has no channels");
  return image;
}

int orientationOf(const OIIO::ImageSpec& spec) {
  const int o = spec.get_int_attribute("Orientation", 1);
  return o >= 1 && o <= 8 ? o : 1;
}

// ---------------------------------------------------------------------------------------------
// Decoding rows.

bool isLinearName(std::string cs) {
  cs = lowerAscii(cs);
  return cs == "linear" || cs == "scene_linear" || cs == "lin_srgb" || cs == "lin_rec709" || cs == "acescg" ||
         cs == "aces2065-1" || cs == "aces" || cs.rfind("linear", 0) == 0 || cs.rfind("lin_", 0) == 0;
}

// Readers that deliver straight (unassociated) colour without saying so in the spec.
bool straightAlphaFormat(const std::string& format) {
  return format == "png" || format == "jpeg2000" || format == "bmp" || format == "gif" || format == "ico" ||
         format == "dds" || format == "sgi" || format == "jpeg" || format == "pnm";
}

enum class Transfer { kSrgb, kLinear, kGamma };

struct Decoding {
  int channels = 0;                          // in the file
  int used = 0;                              // min(channels, 4)
  bool has_alpha = false;                    // used is 2 or 4
  bool associated = false;                   // colour already multiplied by alpha in the file
  Transfer transfer = Transfer::kSrgb;       // of integer channels; float channels are linear
  float gamma = 1.0f;                        // kGamma: linear = encoded^gamma
  std::array<OIIO::TypeDesc, 4> type;        // of the used channels
  std::array<size_t, 4> offset{};            // byte offset of the used channels in a native pixel
  size_t pixel_bytes = 0;                    // native pixel, all channels
  bool uniform8 = false, uniform16 = false;  // every used channel is UINT8 / UINT16
};

float decodeTransfer(const Decoding& d, float v) {
  switch (d.transfer) {
    case Transfer::kSrgb:
      return srgbToLinear(v);
    case Transfer::kLinear:
      return v;
    case Transfer::kGamma:
      return std::pow(v, d.gamma);
  }
  return v;
}

uint16_t unorm16(float v) {
  v = v < 0.0f ? 0.0f : (v > 1.0f ? 1.0f : v);
  return static_cast<uint16_t>(v * 65535.0f + 0.5f);
}

// sRGB code value / 65535 -> linear, shared by every 16-bit sRGB read (256 KiB, built once).
const std::vector<float>& srgb16Table() {
  static const std::vector<float> table = [] {
    std::vector<float> t(65536);
    for (int i = 0; i < 65536; ++i) t[static_cast<size_t>(i)] = srgbToLinear(static_cast<float>(i) / 65535.0f);
    return t;
  }();
  return table;
}

// Converts native rows to premultiplied linear RGBA16.
class RowDecoder {
 public:
  RowDecoder(const Decoding& d, int width) : d_(d), width_(width) {
    if (d.uniform8 || d.uniform16) {
      const int n = d.uniform8 ? 256 : 65536;
      const float max = static_cast<float>(n - 1);
      if (d.uniform16 && d.transfer == Transfer::kSrgb) {
        table_ = &srgb16Table();
      } else {
        own_table_.resize(static_cast<size_t>(n));
        for (int i = 0; i < n; ++i) own_table_[static_cast<size_t>(i)] = decodeTransfer(d, static_cast<float>(i) / max);
        table_ = &own_table_;
      }
    }
    if (!table_ || d.associated) floats_.resize(static_cast<size_t>(width) * 4);
  }

  void decode(const uint8_t* row, uint16_t* out) {
    if (table_ && !d_.associated) {
      if (d_.uniform8)
        decodeTable<uint8_t>(row, out);
      else
        decodeTable<uint16_t>(row, out);
    } else {
      decodeGeneric(row, out);
    }
  }

 private:
  // Integer channels through the transfer table; alpha (straight or absent) multiplies after, as
  // 16-bit alpha A: colour = round(linear * A), the same arithmetic as toLinear(Image8).
  template <typename T>
  void decodeTable(const uint8_t* row, uint16_t* out) const {
    const float* table = table_->data();
    const uint32_t to16 = sizeof(T) == 1 ? 257 : 1;  // v * 257 = v / 255 * 65535 exactly
    const size_t step = d_.pixel_bytes;
    auto at = [&](const uint8_t* px, int c) {
      T v;
      std::memcpy(&v, px + d_.offset[static_cast<size_t>(c)], sizeof v);
      return v;
    };
    for (int x = 0; x < width_; ++x, row += step, out += 4) {
      float rgb[3];
      uint32_t a = 65535;
      switch (d_.used) {
        case 1:
          rgb[0] = rgb[1] = rgb[2] = table[at(row, 0)];
          break;
        case 2:
          rgb[0] = rgb[1] = rgb[2] = table[at(row, 0)];
          a = at(row, 1) * to16;
          break;
        default:
          for (int c = 0; c < 3; ++c) rgb[c] = table[at(row, c)];
          if (d_.used == 4) a = at(row, 3) * to16;
      }
      const float af = static_cast<float>(a);
      for (int c = 0; c < 3; ++c) out[c] = static_cast<uint16_t>(rgb[c] * af + 0.5f);  // table values are in [0, 1]
      out[3] = static_cast<uint16_t>(a);
    }
  }

  // Anything else: OpenImageIO converts each used channel to normalized float, then transfer,
  // (un)premultiplication and clamping here.
  void decodeGeneric(const uint8_t* row, uint16_t* out) {
    float* f = floats_.data();
    for (int c = 0; c < d_.used; ++c)
      OIIO::convert_image(1, width_, 1, 1, row + d_.offset[static_cast<size_t>(c)], d_.type[static_cast<size_t>(c)],
                          static_cast<OIIO::stride_t>(d_.pixel_bytes), OIIO::AutoStride, OIIO::AutoStride, f + c,
                          OIIO::TypeFloat, 4 * sizeof(float), OIIO::AutoStride, OIIO::AutoStride);
    const int alpha_channel = d_.has_alpha ? d_.used - 1 : -1;
    const int colour_channels = d_.used >= 3 ? 3 : 1;
    for (int x = 0; x < width_; ++x, f += 4, out += 4) {
      float a = 1.0f;
      if (alpha_channel >= 0) {
        a = f[alpha_channel];
        a = std::isfinite(a) ? std::clamp(a, 0.0f, 1.0f) : 0.0f;
      }
      float rgb[3];
      for (int c = 0; c < colour_channels; ++c) {
        float v = f[c];
        v = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
        if (d_.type[static_cast<size_t>(c)].is_floating_point()) {
          // Linear already; associated colour may not exceed its alpha.
          rgb[c] = d_.associated ? std::min(v, a) : v * a;
        } else if (d_.associated) {
          rgb[c] = a > 0.0f ? decodeTransfer(d_, std::min(1.0f, v / a)) * a : 0.0f;
        } else {
          rgb[c] = decodeTransfer(d_, v) * a;
        }
      }
      if (colour_channels == 1) rgb[1] = rgb[2] = rgb[0];
      for (int c = 0; c < 3; ++c) out[c] = unorm16(rgb[c]);
      out[3] = unorm16(a);
    }
  }

  const Decoding& d_;
  int width_;
  const std::vector<float>* table_ = nullptr;
  std::vector<float> own_table_;
  std::vector<float> floats_;
};

Decoding decodingFor(const OpenImage& image) {
  const OIIO::ImageSpec& spec = image.spec;
  Decoding d;
  d.channels = spec.nchannels;
  d.used = std::min(spec.nchannels, 4);
  d.has_alpha = d.used == 2 || d.used == 4;
  d.associated =
      d.has_alpha && spec.get_int_attribute("oiio:UnassociatedAlpha", 0) != 1 && !straightAlphaFormat(image.format);
  const std::string cs = std::string(spec.get_string_attribute("oiio:ColorSpace"));
  const float gamma = spec.get_float_attribute("oiio:Gamma", 0.0f);
  if (isLinearName(cs)) {
    d.transfer = Transfer::kLinear;
  } else if (lowerAscii(cs).rfind("gamma", 0) == 0 && gamma > 0.0f) {
    d.transfer = gamma == 1.0f ? Transfer::kLinear : Transfer::kGamma;
    d.gamma = gamma;
  }
  d.pixel_bytes = spec.pixel_bytes(true);
  size_t offset = 0;
  d.uniform8 = d.uniform16 = true;
  for (int c = 0; c < spec.nchannels; ++c) {
    const OIIO::TypeDesc t = spec.channelformat(c);
    if (c < d.used) {
      d.type[static_cast<size_t>(c)] = t;
      d.offset[static_cast<size_t>(c)] = offset;
      d.uniform8 &= t == OIIO::TypeDesc::UINT8;
      d.uniform16 &= t == OIIO::TypeDesc::UINT16;
    }
    offset += t.size();
  }
  return d;
}

// Where raw pixel (x, y) of a w x h image goes in the displayed image (EXIF orientation o), as the
// index of row y's first pixel and the step between consecutive x, in pixels.
struct RowPlacement {
  int64_t start, step;
};
RowPlacement placeRow(int o, int64_t w, int64_t h, int64_t y) {
  switch (o) {
    case 2:
      return {y * w + w - 1, -1};  // mirrored left-right
    case 3:
      return {(h - 1 - y) * w + w - 1, -1};  // rotated 180
    case 4:
      return {(h - 1 - y) * w, 1};  // mirrored top-bottom
    case 5:
      return {y, h};  // transposed: raw (x, y) -> (y, x), displayed width h
    case 6:
      return {h - 1 - y, h};  // rotate 90 clockwise: raw (x, y) -> (h - 1 - y, x)
    case 7:
      return {(w - 1) * h + h - 1 - y, -h};  // transverse: raw (x, y) -> (h - 1 - y, w - 1 - x)
    case 8:
      return {(w - 1) * h + y, -h};  // rotate 90 counter-clockwise: raw (x, y) -> (y, w - 1 - x)
    default:
      return {y * w, 1};
  }
}

Expected<LinearImage> decodePixels(OpenImage& image, const ImageReadOptions& options) {
  const OIIO::ImageSpec& spec = image.spec;
  const int w = spec.width, h = spec.height;
  const int o = options.apply_orientation ? orientationOf(spec) : 1;
  const Decoding d = decodingFor(image);

  LinearImage out;
  out.width = o >= 5 ? h : w;
  out.height = o >= 5 ? w : h;
  const size_t row_bytes = d.pixel_bytes * static_cast<size_t>(w);
  // About 1 MiB of native rows per read; tiled files are read a row of tiles at a time.
  int rows = static_cast<int>(std::clamp<size_t>((size_t{1} << 20) / std::max<size_t>(row_bytes, 1), 1, 1 << 20));
  if (spec.tile_width > 0) {
    const int th = std::max(1, spec.tile_height);
    rows = (rows + th - 1) / th * th;
  } else {
    const int rps = spec.get_int_attribute("tiff:RowsPerStrip", 0);
    if (rps > 0 && static_cast<size_t>(rps) * row_bytes <= (size_t{4} << 20)) rows = (rows + rps - 1) / rps * rps;
  }
  rows = std::min(rows, h);
  std::vector<uint8_t> strip;
  std::vector<uint16_t> decoded;
  auto cannotAllocate = [&] {
    return resourceExhausted(image.name + ": cannot allocate " + std::to_string(w) + " x " + std::to_string(h) +
                             " pixels");
  };
  try {
    strip.resize(row_bytes * static_cast<size_t>(rows));
    decoded.resize(static_cast<size_t>(w) * 4);
  } catch (const std::bad_alloc&) {
    return cannotAllocate();
  }
  RowDecoder decoder(d, w);
  OIIO::ImageInput& in = *image.in;
  for (int y0 = 0; y0 < h; y0 += rows) {
    const int y1 = std::min(h, y0 + rows);
    const bool ok = spec.tile_width > 0 ? in.read_tiles(0, 0, spec.x, spec.x + w, spec.y + y0, spec.y + y1, spec.z,
                                                        spec.z + 1, 0, spec.nchannels, OIIO::TypeUnknown, strip.data())
                                        : in.read_scanlines(0, 0, spec.y + y0, spec.y + y1, spec.z, 0, spec.nchannels,
                                                            OIIO::TypeUnknown, strip.data());
    // A reader may return partial data and only record an error (libjpeg warns about a
    // premature end of data and pads the rest): either way the image is not usable.
    if (!ok || in.has_error() || OIIO::has_error())
      return parseError(image.name + ": corrupt or truncated " + displayName(image.format) + " data (rows " +
                        std::to_string(y0) + " to " + std::to_string(y1 - 1) + " of " + std::to_string(h) +
                        "): " + image.errors());
    // The image is allocated (and zero-filled) only once its first rows have decoded, so that a
    // header claiming far more pixels than the data behind it is mostly found out before: a
    // 132-byte TIFF claiming 16384 x 16384 cost 2.2 GB and 1 s. (PNG and JPEG claims are also
    // checked against their bytes before opening, see checkBacking.)
    if (y0 == 0) {
      try {
        out.rgba.resize(static_cast<size_t>(w) * static_cast<size_t>(h) * 4);
      } catch (const std::bad_alloc&) {
        return cannotAllocate();
      }
    }
    for (int y = y0; y < y1; ++y) {
      decoder.decode(strip.data() + static_cast<size_t>(y - y0) * row_bytes, decoded.data());
      const RowPlacement p = placeRow(o, w, h, y);
      if (p.step == 1) {
        std::memcpy(out.rgba.data() + p.start * 4, decoded.data(), decoded.size() * sizeof(uint16_t));
      } else {
        uint16_t* dst = out.rgba.data() + p.start * 4;
        const uint16_t* s = decoded.data();
        for (int x = 0; x < w; ++x, s += 4, dst += p.step * 4) std::memcpy(dst, s, 4 * sizeof(uint16_t));
      }
    }
  }
  if (!in.close() || in.has_error())
    return parseError(image.name + ": corrupt " + displayName(image.format) + " data: " + image.errors());
  return out;
}

Expected<LinearImage> readOpened(Expected<std::unique_ptr<OpenImage>> opened, const ImageReadOptions& options) {
  if (!opened) {
    OIIO::geterror();
    return opened.status();
  }
  return decodePixels(**opened, options);
}

// ---------------------------------------------------------------------------------------------
// The codec the module hands out.

class OiioImageCodec final : public ImageCodec {
 public:
  Expected<ImageInfo> probe(const std::string& path, const ImageReadOptions& options) const override {
    auto opened = openImage(path, &path, {}, options);
    if (!opened) {
      OIIO::geterror();
      return opened.status();
    }
    const OpenImage& image = **opened;
    ImageInfo info;
    info.width = image.spec.width;
    info.height = image.spec.height;
    info.channels = image.spec.nchannels;
    info.format = image.format;
    info.orientation = orientationOf(image.spec);
    return info;
  }

  Expected<LinearImage> read(const std::string& path, const ImageReadOptions& options) const override {
    return readOpened(openImage(path, &path, {}, options), options);
  }

  Expected<LinearImage> readFromMemory(std::span<const uint8_t> bytes, const std::string& name,
                                       const ImageReadOptions& options) const override {
    return readOpened(openImage(name, nullptr, bytes, options), options);
  }

  Expected<std::vector<uint8_t>> encode(const Image8& image, const ImageWriteOptions& options) const override {
    const bool png = options.format == ImageFileFormat::kPng;
    std::vector<uint8_t> bytes;
    {
      OIIO::Filesystem::IOVecOutput proxy(bytes);
      std::unique_ptr<OIIO::ImageOutput> out = OIIO::ImageOutput::create(png ? "png" : "jpeg");
      if (!out || !out->supports("ioproxy")) {
        const std::string why = OIIO::geterror();
        return ioError(std::string("OpenImageIO cannot encode ") + (png ? "PNG" : "JPEG") + " in memory: " + why);
      }
      // JPEG has no alpha: a 3-channel spec, fed the RGBA pixels with a 4-byte stride.
      OIIO::ImageSpec spec(image.width, image.height, png ? 4 : 3, OIIO::TypeDesc::UINT8);
      spec.attribute("oiio:ColorSpace", "sRGB");
      if (png) {
        spec.attribute("oiio:UnassociatedAlpha", 1);  // store straight alpha as is (no un-premultiply)
        spec.attribute("png:compressionLevel", options.png_compression);
        if (options.png_fast) {
          spec.attribute("png:filter", 0x10);  // libpng's PNG_FILTER_SUB
          spec.attribute("compression", "rle");  // OpenImageIO's name for Z_RLE
        }
      } else {
        spec.attribute("Compression", "jpeg:" + std::to_string(options.jpeg_quality));
      }
      out->set_ioproxy(&proxy);
      const bool ok = out->open(png ? "memory.png" : "memory.jpg", spec) &&
                      out->write_image(OIIO::TypeDesc::UINT8, image.rgba.data(), 4, OIIO::stride_t(image.width) * 4) &&
                      out->close();
      if (!ok || out->has_error()) {
        std::string why = out->geterror();
        why += OIIO::geterror();
        return ioError(std::string("encoding ") + (png ? "PNG" : "JPEG") + " failed: " + why);
      }
    }
    OIIO::geterror();
    return bytes;
  }
};

}  // namespace
}  // namespace flexi

// The module's one exported symbol (the rest is hidden: -fvisibility=hidden in core/CMakeLists.txt).
extern "C" __attribute__((visibility("default"))) const flexi::ImageCodec* flexi_image_codec(int abi) {
  static const flexi::OiioImageCodec codec;
  return abi == flexi::kImageCodecAbi ? &codec : nullptr;
}
