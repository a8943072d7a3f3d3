#pragma once
// Helpers of the session store tests: a temp directory per test, string concatenation.

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <initializer_list>
#include <random>
#include <string>
#include <string_view>

#include "server/store/sqlite_store.h"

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

/// True when the SQLite store in `data_dir` has a row for asset `id` (read directly, beside the
/// store, with a connection of its own).
inline bool sqliteAssetRowExists(const std::filesystem::path& data_dir, const std::string& id) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2((data_dir / kSqliteDatabaseFileName).c_str(), &db, SQLITE_OPEN_READONLY, nullptr),
            SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, "SELECT 1 FROM assets WHERE id = ?1", -1, &st, nullptr), SQLITE_OK);
  sqlite3_bind_text(st, 1, id.c_str(), -1, SQLITE_TRANSIENT);
  const int rc = sqlite3_step(st);
  EXPECT_TRUE(rc == SQLITE_ROW || rc == SQLITE_DONE) << sqlite3_errmsg(db);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return rc == SQLITE_ROW;
}

}  // namespace flexi::server::testing
