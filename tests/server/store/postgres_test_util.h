#pragma once
// Helpers of the PostgreSQL store tests: the test server's conninfo (FLEXI_TEST_POSTGRES, set by
// tests/server/store/with_postgres.sh), a fresh schema per test, and a plain libpq connection
// beside the store to look at or tamper with what it wrote.

#include <libpq-fe.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "tests/server/store/store_test_util.h"

namespace flexi::server::testing {

/// The test server's conninfo, or "" when FLEXI_TEST_POSTGRES is unset.
inline std::string testPostgresConninfo() {
  const char* v = std::getenv("FLEXI_TEST_POSTGRES");
  return v ? std::string(v) : std::string();
}

/// Why the PostgreSQL cases skip without a server.
inline const char* kNoPostgresReason =
    "FLEXI_TEST_POSTGRES is not set (a libpq conninfo); the ctest store.postgresql runs these cases against a "
    "throwaway server: tests/server/store/with_postgres.sh <this test binary>";

/// A schema name no other test (or test process) uses: t_<pid>_<n>_<random>.
inline std::string uniqueSchemaName(const std::string& tag = "t") {
  static std::atomic<int> counter{0};
  std::random_device rd;
  return cat(
      {tag, "_", std::to_string(::getpid()), "_", std::to_string(counter++), "_", std::to_string(rd() % 100000)});
}

/// A libpq connection for the test itself (not the store's). Failures are reported as "" / false
/// results plus the message in error(); the tests assert on them.
class PgAdmin {
 public:
  explicit PgAdmin(const std::string& conninfo) : conn_(PQconnectdb(conninfo.c_str())) {}
  PgAdmin(const PgAdmin&) = delete;
  PgAdmin& operator=(const PgAdmin&) = delete;
  ~PgAdmin() { PQfinish(conn_); }

  bool ok() const { return PQstatus(conn_) == CONNECTION_OK; }
  std::string error() const { return PQerrorMessage(conn_); }

  /// Runs SQL (several statements allowed); true when the last one succeeded.
  bool exec(const std::string& sql) {
    PGresult* r = PQexec(conn_, sql.c_str());
    const bool good = PQresultStatus(r) == PGRES_COMMAND_OK || PQresultStatus(r) == PGRES_TUPLES_OK;
    if (!good) last_error_ = PQresultErrorMessage(r);
    PQclear(r);
    return good;
  }
  /// The first column of every row (text), of a query with text parameters $1, $2, ...
  std::vector<std::string> column(const std::string& sql, const std::vector<std::string>& params = {}) {
    std::vector<const char*> values;
    for (const std::string& p : params) values.push_back(p.c_str());
    PGresult* r =
        PQexecParams(conn_, sql.c_str(), static_cast<int>(values.size()), nullptr, values.data(), nullptr, nullptr, 0);
    std::vector<std::string> out;
    if (PQresultStatus(r) == PGRES_TUPLES_OK) {
      for (int i = 0; i < PQntuples(r); ++i) out.emplace_back(PQgetvalue(r, i, 0));
    } else {
      last_error_ = PQresultErrorMessage(r);
    }
    PQclear(r);
    return out;
  }
  /// The single value of a one-row, one-column query ("" when there is none).
  std::string value(const std::string& sql, const std::vector<std::string>& params = {}) {
    std::vector<std::string> col = column(sql, params);
    return col.empty() ? std::string() : col[0];
  }
  const std::string& lastError() const { return last_error_; }
  /// Terminates every other backend whose application_name is `name`; returns how many.
  int terminate(const std::string& name) {
    return std::atoi(value("SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity "
                           "WHERE application_name = $1 AND pid <> pg_backend_pid()",
                           {name})
                         .c_str());
  }
  /// Backends whose application_name is `name`.
  int backends(const std::string& name) {
    return std::atoi(
        value("SELECT count(*) FROM pg_stat_activity WHERE application_name = $1 AND pid <> pg_backend_pid()", {name})
            .c_str());
  }

 private:
  PGconn* conn_;
  std::string last_error_;
};

/// `name` as a quoted SQL identifier.
inline std::string quoteIdent(const std::string& name) {
  std::string out = "\"";
  for (char c : name) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

/// A schema dropped (with everything in it) at scope exit.
class TempSchema {
 public:
  explicit TempSchema(std::string conninfo, const std::string& tag = "t")
      : conninfo_(std::move(conninfo)), name_(uniqueSchemaName(tag)) {}
  TempSchema(const TempSchema&) = delete;
  TempSchema& operator=(const TempSchema&) = delete;
  ~TempSchema() {
    PgAdmin admin(conninfo_);
    if (admin.ok()) admin.exec("DROP SCHEMA IF EXISTS " + quoteIdent(name_) + " CASCADE");
  }
  const std::string& name() const { return name_; }
  const std::string& conninfo() const { return conninfo_; }

 private:
  std::string conninfo_;
  std::string name_;
};

}  // namespace flexi::server::testing
