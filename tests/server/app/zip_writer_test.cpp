// The in-memory ZIP writer (server/app/zip_writer.h): read back by an independent reader written
// against the APPNOTE layout with zlib's inflate (tests/server/app/zip_test_util.h), and by
// Python's zipfile where python3 exists.
#include "server/app/zip_writer.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>

#include "tests/server/app/zip_test_util.h"

namespace flexi::server {
namespace {

using test::readZip;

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
