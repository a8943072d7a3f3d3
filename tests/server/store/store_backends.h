#pragma once
// The store contract tests run against every SessionStore implementation: a StoreHome is where one
// test's stores live (SQLite: a temp directory; PostgreSQL: a fresh schema in the database named by
// FLEXI_TEST_POSTGRES), so that a test can open a store, reopen it, or open a second one on the
// same data, and check what the backend holds physically beside the interface.

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cstddef>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <ostream>
#include <string>

#include "server/store/postgres_store.h"
#include "server/store/session_store.h"
#include "server/store/sqlite_store.h"
#include "tests/server/store/postgres_test_util.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server::testing {

enum class Backend { kSqlite, kPostgres };

inline const char* backendName(Backend b) { return b == Backend::kSqlite ? "sqlite" : "postgresql"; }
/// gtest prints the parameter by name (ctest's test list, failure messages).
inline void PrintTo(Backend b, std::ostream* os) { *os << backendName(b); }

/// Limits a test may lower (0: the backend's default).
struct StoreLimits {
  std::size_t max_asset_bytes = 0;
  std::size_t max_json_bytes = 0;
};

class StoreHome {
 public:
  virtual ~StoreHome() = default;
  /// A store on this home's data (a new store object each call: open twice for two "nodes").
  virtual Expected<std::unique_ptr<SessionStore>> open(const StoreLimits& limits = {}) = 0;
  /// Expects asset `id` to be physically stored or not, read beside the store (SQLite: its row and
  /// its file, each; PostgreSQL: its row).
  virtual void expectAssetStored(const std::string& id, bool stored) = 0;
  /// How many assets are physically stored (SQLite: files in assets/; PostgreSQL: rows).
  virtual std::size_t storedAssetCount() = 0;
};

class SqliteHome final : public StoreHome {
 public:
  Expected<std::unique_ptr<SessionStore>> open(const StoreLimits& limits) override {
    SqliteStoreOptions o;
    if (limits.max_asset_bytes) o.max_asset_bytes = limits.max_asset_bytes;
    if (limits.max_json_bytes) o.max_json_bytes = limits.max_json_bytes;
    return openSqliteStore(dir_.str(), o);
  }
  void expectAssetStored(const std::string& id, bool stored) override {
    EXPECT_EQ(sqliteAssetRowExists(dir_.path(), id), stored) << "asset row " << id;
    EXPECT_EQ(std::filesystem::exists(dir_.path() / "assets" / id), stored) << "asset file " << id;
  }
  std::size_t storedAssetCount() override {
    std::size_t n = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir_.path() / "assets")) {
      (void)e;
      ++n;
    }
    return n;
  }
  const TempDir& dir() const { return dir_; }

 private:
  TempDir dir_;
};

class PostgresHome final : public StoreHome {
 public:
  explicit PostgresHome(const std::string& conninfo) : schema_(conninfo) {}
  Expected<std::unique_ptr<SessionStore>> open(const StoreLimits& limits) override {
    PostgresStoreOptions o;
    o.schema = schema_.name();
    o.pool_size = 4;
    if (limits.max_asset_bytes) o.max_asset_bytes = limits.max_asset_bytes;
    if (limits.max_json_bytes) o.max_json_bytes = limits.max_json_bytes;
    return openPostgresStore(schema_.conninfo(), o);
  }
  void expectAssetStored(const std::string& id, bool stored) override {
    PgAdmin admin(schema_.conninfo());
    EXPECT_EQ(admin.value(cat({"SELECT count(*) FROM ", quoteIdent(schema_.name()), ".assets WHERE id = $1"}), {id}),
              stored ? "1" : "0")
        << "asset row " << id << " " << admin.lastError();
  }
  std::size_t storedAssetCount() override {
    PgAdmin admin(schema_.conninfo());
    const std::string n = admin.value(cat({"SELECT count(*) FROM ", quoteIdent(schema_.name()), ".assets"}));
    return static_cast<std::size_t>(std::strtoul(n.c_str(), nullptr, 10));
  }
  const TempSchema& schema() const { return schema_; }

 private:
  TempSchema schema_;
};

/// A fresh home for `backend`, or null with the reason to skip (no PostgreSQL server configured).
inline std::unique_ptr<StoreHome> makeStoreHome(Backend backend, std::string* skip_reason) {
  if (backend == Backend::kSqlite) return std::make_unique<SqliteHome>();
  const std::string conninfo = testPostgresConninfo();
  if (conninfo.empty()) {
    *skip_reason = kNoPostgresReason;
    return nullptr;
  }
  return std::make_unique<PostgresHome>(conninfo);
}

/// Fixture of the contract tests: TEST_P(SessionStoreContract, ...) runs once per backend.
class SessionStoreContract : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override {
    std::string reason;
    home_ = makeStoreHome(GetParam(), &reason);
    if (!home_) GTEST_SKIP() << reason;
  }
  /// A store on the test's data; null (with a failure recorded) when it does not open.
  std::unique_ptr<SessionStore> open(const StoreLimits& limits = {}) {
    Expected<std::unique_ptr<SessionStore>> store = home_->open(limits);
    if (!store) ADD_FAILURE() << store.status().toString();
    return store ? std::move(store).value() : nullptr;
  }
  StoreHome& home() { return *home_; }

  std::unique_ptr<StoreHome> home_;
};

}  // namespace flexi::server::testing
