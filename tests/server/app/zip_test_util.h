#pragma once
// An independent reader of the ZIP archives server/app/zip_writer.h writes, for the tests: the
// APPNOTE layout (end of central directory, central directory, local headers) with zlib's inflate
// and a CRC-32 check of every entry. Layout errors fail the calling test.

#include <gtest/gtest.h>
#include <zlib.h>

#include <cstdint>
#include <map>
#include <string>

namespace flexi::server::test {

inline uint32_t zipGet32(const std::string& s, size_t at) {
  return uint32_t(uint8_t(s[at])) | uint32_t(uint8_t(s[at + 1])) << 8 | uint32_t(uint8_t(s[at + 2])) << 16 |
         uint32_t(uint8_t(s[at + 3])) << 24;
}
inline uint32_t zipGet16(const std::string& s, size_t at) {
  return uint32_t(uint8_t(s[at])) | uint32_t(uint8_t(s[at + 1])) << 8;
}

/// Name → contents, through the central directory and each local header (no archive comment).
inline std::map<std::string, std::string> readZip(const std::string& zip) {
  std::map<std::string, std::string> files;
  EXPECT_GE(zip.size(), 22u) << "shorter than an end-of-central-directory record";
  if (zip.size() < 22) return files;
  const size_t end = zip.size() - 22;
  EXPECT_EQ(zipGet32(zip, end), 0x06054b50u);
  const uint32_t count = zipGet16(zip, end + 10);
  size_t cd = zipGet32(zip, end + 16);
  for (uint32_t k = 0; k < count; ++k) {
    if (cd + 46 > end) {
      ADD_FAILURE() << "central directory entry " << k << " runs past the end";
      return files;
    }
    EXPECT_EQ(zipGet32(zip, cd), 0x02014b50u);
    const uint32_t crc = zipGet32(zip, cd + 16), csize = zipGet32(zip, cd + 20), usize = zipGet32(zip, cd + 24);
    const uint32_t nlen = zipGet16(zip, cd + 28), elen = zipGet16(zip, cd + 30), clen = zipGet16(zip, cd + 32);
    const uint32_t local = zipGet32(zip, cd + 42);
    const std::string name = zip.substr(cd + 46, nlen);
    EXPECT_EQ(zipGet32(zip, local), 0x04034b50u);
    EXPECT_EQ(zipGet16(zip, local + 8), 8u);  // deflate
    const size_t data = local + 30 + zipGet16(zip, local + 26) + zipGet16(zip, local + 28);
    if (data + csize > zip.size()) {
      ADD_FAILURE() << name << ": data runs past the end";
      return files;
    }
    std::string out(usize, '\0');
    z_stream z{};
    inflateInit2(&z, -15);
    z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(zip.data() + data));
    z.avail_in = csize;
    z.next_out = reinterpret_cast<Bytef*>(out.data());
    z.avail_out = usize;
    EXPECT_EQ(inflate(&z, Z_FINISH), Z_STREAM_END) << name;
    inflateEnd(&z);
    EXPECT_EQ(uint32_t(crc32(0, reinterpret_cast<const Bytef*>(out.data()), usize)), crc) << name;
    files[name] = out;
    cd += 46 + nlen + elen + clen;
  }
  return files;
}

}  // namespace flexi::server::test
