#include "server/app/zip_writer.h"

#include <zlib.h>

#include <cstdint>
#include <limits>
#include <vector>

namespace flexi::server {
namespace {

void put16(std::string& out, uint32_t v) {
  out += static_cast<char>(v & 0xff);
  out += static_cast<char>((v >> 8) & 0xff);
}
void put32(std::string& out, uint32_t v) {
  put16(out, v & 0xffff);
  put16(out, v >> 16);
}

Expected<std::string> deflateRaw(std::string_view data) {
  z_stream z{};
  if (deflateInit2(&z, 6, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) != Z_OK) return invalidArgument("zlib: deflateInit2 failed");
  std::string out(deflateBound(&z, static_cast<uLong>(data.size())), '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  z.avail_in = static_cast<uInt>(data.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&z, Z_FINISH);
  const size_t written = out.size() - z.avail_out;
  deflateEnd(&z);
  if (rc != Z_STREAM_END) return invalidArgument("zlib: deflate did not finish");
  out.resize(written);
  return out;
}

}  // namespace

Expected<std::string> writeZip(std::span<const ZipEntry> entries) {
  if (entries.size() > 65535) return resourceExhausted("a ZIP without ZIP64 holds at most 65,535 files");
  constexpr uint32_t kDosDate = (0 << 9) | (1 << 5) | 1;  // 1980-01-01, the epoch of ZIP dates
  std::string out, central;
  for (const ZipEntry& e : entries) {
    if (e.name.empty() || e.name.front() == '/' || e.name.find("..") != std::string::npos || e.name.size() > 65535)
      return invalidArgument("zip: bad entry name \"" + e.name + "\"");
    if (e.data.size() > std::numeric_limits<uint32_t>::max()) return resourceExhausted("zip: " + e.name + " is over 4 GiB");
    FLEXI_ASSIGN_OR_RETURN(std::string packed, deflateRaw(e.data));
    const uint32_t crc = static_cast<uint32_t>(
        crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(e.data.data()), static_cast<uInt>(e.data.size())));
    const uint64_t offset = out.size();
    if (offset + 30 + e.name.size() + packed.size() > std::numeric_limits<uint32_t>::max())
      return resourceExhausted("zip: the archive would exceed 4 GiB");
    put32(out, 0x04034b50);
    put16(out, 20);  // version needed: 2.0 (deflate)
    put16(out, 0);   // flags
    put16(out, 8);   // deflate
    put16(out, 0);   // time
    put16(out, kDosDate);
    put32(out, crc);
    put32(out, static_cast<uint32_t>(packed.size()));
    put32(out, static_cast<uint32_t>(e.data.size()));
    put16(out, static_cast<uint32_t>(e.name.size()));
    put16(out, 0);  // extra
    out += e.name;
    out += packed;
    put32(central, 0x02014b50);
    put16(central, (3 << 8) | 20);  // made by: Unix, 2.0
    put16(central, 20);
    put16(central, 0);
    put16(central, 8);
    put16(central, 0);
    put16(central, kDosDate);
    put32(central, crc);
    put32(central, static_cast<uint32_t>(packed.size()));
    put32(central, static_cast<uint32_t>(e.data.size()));
    put16(central, static_cast<uint32_t>(e.name.size()));
    put16(central, 0);           // extra
    put16(central, 0);           // comment
    put16(central, 0);           // disk
    put16(central, 0);           // internal attributes
    put32(central, 0644u << 16);  // external: a regular file, rw-r--r--
    put32(central, static_cast<uint32_t>(offset));
    central += e.name;
  }
  const uint64_t cd_offset = out.size();
  if (cd_offset + central.size() > std::numeric_limits<uint32_t>::max())
    return resourceExhausted("zip: the archive would exceed 4 GiB");
  out += central;
  put32(out, 0x06054b50);
  put16(out, 0);
  put16(out, 0);
  put16(out, static_cast<uint32_t>(entries.size()));
  put16(out, static_cast<uint32_t>(entries.size()));
  put32(out, static_cast<uint32_t>(central.size()));
  put32(out, static_cast<uint32_t>(cd_offset));
  put16(out, 0);  // comment
  return out;
}

}  // namespace flexi::server
