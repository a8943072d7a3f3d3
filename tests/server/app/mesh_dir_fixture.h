#pragma once
// A per-test temporary directory holding a small capped cylinder as OBJ bytes (what a client
// uploads to create a session), removed when the test ends: the SessionManager tests' common setup.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/io/obj_writer.h"
#include "core/mesh/primitives.h"

namespace flexi::server {

struct MeshDirFixture {
  std::filesystem::path dir;
  std::string obj;
  /// `prefix`: the directory's name before the process id and the test's name.
  explicit MeshDirFixture(const std::string& prefix) {
    dir = std::filesystem::temp_directory_path() / (prefix + std::to_string(::getpid()) + "_" +
                                                    ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir);
    EXPECT_TRUE(writeObj(makeCylinder(1.0, 2.0, 16, 4, true), (dir / "m.obj").string()).isOk());
    std::ifstream in(dir / "m.obj", std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    obj = s.str();
  }
  ~MeshDirFixture() { std::filesystem::remove_all(dir); }
};

}  // namespace flexi::server
