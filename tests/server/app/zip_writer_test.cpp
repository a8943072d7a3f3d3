// The in-memory ZIP writer (server/app/zip_writer.h): read back by an independent reader written
// against the APPNOTE layout with zlib's inflate, and by Python's zipfile where python3 exists.
#include "server/app/zip_writer.h"

#include <gtest/gtest.h>
#include <zlib.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>

namespace flexi::server {
namespace {

uint32_t get32(const std::string& s, size_t at) {
  return uint32_t(uint8_t(s[at])) | uint32_t(uint8_t(s[at + 1])) << 8 | uint32_t(uint8_t(s[at + 2])) << 16 |
         uint32_t(uint8_t(s[at + 3])) << 24;
}
uint32_t get16(const std::string& s, size_t at) { return uint32_t(uint8_t(s[at])) | uint32_t(uint8_t(s[at + 1])) << 8; }

// Name → contents, through the central directory and each local header.
std::map<std::string, std::string> readZip(const std::string& zip) {
  std::map<std::string, std::string> files;
  const size_t end = zip.size() - 22;
  EXPECT_EQ(get32(zip, end), 0x06054b50u);
  const uint32_t count = get16(zip, end + 10);
  size_t cd = get32(zip, end + 16);
  for (uint32_t k = 0; k < count; ++k) {
    EXPECT_EQ(get32(zip, cd), 0x02014b50u);
    const uint32_t crc = get32(zip, cd + 16), csize = get32(zip, cd + 20), usize = get32(zip, cd + 24);
    const uint32_t nlen = get16(zip, cd + 28), elen = get16(zip, cd + 30), clen = get16(zip, cd + 32);
    const uint32_t local = get32(zip, cd + 42);
    const std::string name = zip.substr(cd + 46, nlen);
    EXPECT_EQ(get32(zip, local), 0x04034b50u);
    EXPECT_EQ(get16(zip, local + 8), 8u);  // deflate
    const size_t data = local + 30 + get16(zip, local + 26) + get16(zip, local + 28);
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

TEST(ZipWriter, EntriesReadBackExactly) {
  std::mt19937 rng(1);
  std::string random(100000, '\0');
  for (char& c : random) c = char(rng());
  const std::string text(50000, 'v');
  const ZipEntry entries[] = {{"model.obj", text}, {"model.png", random}, {"empty.txt", ""}, {"dir/a.mtl", "newmtl m\n"}};
  auto zip = writeZip(entries);
  ASSERT_TRUE(zip.hasValue()) << zip.status().toString();
  EXPECT_LT(zip->size(), text.size() + random.size() + 1000);  // the text compressed
  const auto files = readZip(*zip);
  ASSERT_EQ(files.size(), 4u);
  EXPECT_EQ(files.at("model.obj"), text);
  EXPECT_EQ(files.at("model.png"), random);
  EXPECT_EQ(files.at("empty.txt"), "");
  EXPECT_EQ(files.at("dir/a.mtl"), "newmtl m\n");
  // Python's zipfile, where there is one, agrees (CRC and structure checked by testzip()).
  if (std::system("python3 -c 'import zipfile' >/dev/null 2>&1") == 0) {
    const auto path = std::filesystem::temp_directory_path() / ("flexi_zip_" + std::to_string(::getpid()) + ".zip");
    std::ofstream(path, std::ios::binary) << *zip;
    const std::string cmd = "python3 -c \"import zipfile,sys; z=zipfile.ZipFile(sys.argv[1]); "
                            "sys.exit(1 if z.testzip() or len(z.namelist())!=4 else 0)\" " +
                            path.string();
    EXPECT_EQ(std::system(cmd.c_str()), 0);
    std::filesystem::remove(path);
  }
}

TEST(ZipWriter, BadNamesAreRefused) {
  for (const char* bad : {"", "/etc/passwd", "../x", "a/../../b"}) {
    const ZipEntry e[] = {{bad, "x"}};
    EXPECT_FALSE(writeZip(e).hasValue()) << bad;
  }
}

}  // namespace
}  // namespace flexi::server
