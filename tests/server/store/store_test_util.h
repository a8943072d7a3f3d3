#pragma once
// Helpers of the session store tests: a temp directory per test, string concatenation.

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <initializer_list>
#include <random>
#include <string>
#include <string_view>

namespace flexi::server::testing {

/// Concatenation by appending: `"e" + std::to_string(i)` trips GCC 12's false -Wrestrict positive
/// (std::operator+(const char*, std::string&&) inlined) under -O2 -Wall.
inline std::string cat(std::initializer_list<std::string_view> parts) {
  std::string out;
  for (std::string_view p : parts) out.append(p);
  return out;
}

/// A fresh directory under the system temp directory, removed with everything in it at scope exit.
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "store") {
    static std::atomic<int> counter{0};
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() / cat({"flexi_", tag, "_", std::to_string(::getpid()), "_",
                                                          std::to_string(counter++), "_", std::to_string(rd())});
    std::filesystem::create_directories(path_);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }

  const std::filesystem::path& path() const { return path_; }
  std::string str() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace flexi::server::testing
