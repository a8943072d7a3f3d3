#include "server/store/postgres_store.h"
#include "server/store/postgres_module.h"

#include <endian.h>
#include <libpq-fe.h>
#include <poll.h>

#include <algorithm>
#include <array>
#include <bitset>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <optional>
#include <type_traits>
#include <utility>
#include <vector>

#include "server/store/sha256.h"
#include "server/store/store_validation.h"

namespace flexi::server {
namespace {

using store_rules::checkAssetId;
using store_rules::checkFence;
using store_rules::checkLeaseArgs;
using store_rules::fenceAdmits;
using store_rules::leaseRefusal;
using store_rules::checkJsonSize;
using store_rules::checkPutAsset;
using store_rules::checkSessionId;
using store_rules::kMaxRevision;
using store_rules::quoteId;

/// PostgreSQL refuses a single value of 1 GB or more; keep a margin for the varlena header.
constexpr std::size_t kMaxValueBytes = (std::size_t{1} << 30) - (std::size_t{1} << 20);
/// A deadlock or serialization failure is retried this many times before it is reported.
constexpr int kMaxConflictRetries = 3;
/// The oldest server version the statements are written for (ON CONFLICT, FOR NO KEY UPDATE, ...).
constexpr int kMinServerVersion = 110000;

std::int64_t nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string trimmed(const char* s) {
  std::string out = s ? s : "";
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
  return out;
}

// ---- Schema -----------------------------------------------------------------------------------------

struct Migration {
  int version;
  const char* name;
  const char* sql;
};

// kMigrations[i] takes the schema from version i to i + 1. Append, never edit a shipped one, and keep
// them additive (new tables, new nullable or defaulted columns) so that nodes still running the
// previous version keep working during a rolling upgrade.
constexpr Migration kMigrations[] = {
    {1, "assets, sessions, journal, snapshots, asset_refs", R"sql(
CREATE TABLE assets(
  id text PRIMARY KEY CHECK (id ~ '^[0-9a-f]{64}$'),  -- lowercase hex SHA-256 of bytes
  media_type bytea NOT NULL,
  size bigint NOT NULL CHECK (size >= 0),             -- octet_length(bytes), without reading them
  bytes bytea NOT NULL,
  created_ms bigint NOT NULL
);
-- Out of line and uncompressed: meshes and images are compressed already.
ALTER TABLE assets ALTER COLUMN bytes SET STORAGE EXTERNAL;
CREATE TABLE sessions(
  id bytea PRIMARY KEY,
  meta_json bytea NOT NULL,
  created_ms bigint NOT NULL,
  last_activity_ms bigint NOT NULL,
  last_revision bigint NOT NULL DEFAULT 0 CHECK (last_revision >= 0)  -- 0: no journal entry yet
);
CREATE INDEX sessions_by_creation ON sessions(created_ms, id);
CREATE TABLE journal(
  session_id bytea NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  revision bigint NOT NULL CHECK (revision >= 1),  -- 1, 2, ... per session without gaps
  edit_json bytea NOT NULL,
  unix_ms bigint NOT NULL,
  PRIMARY KEY(session_id, revision)
);
CREATE TABLE snapshots(  -- the latest snapshot of each session
  session_id bytea PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
  revision bigint NOT NULL,
  state_json bytea NOT NULL,
  unix_ms bigint NOT NULL
);
CREATE TABLE asset_refs(  -- session_id uses asset_id (addAssetRefs)
  session_id bytea NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  asset_id text NOT NULL REFERENCES assets(id),
  PRIMARY KEY(session_id, asset_id)
);
CREATE INDEX asset_refs_by_asset ON asset_refs(asset_id);
)sql"},
    {2, "leases", R"sql(
-- One row per claimed session (session_store.h "Ownership"); it stays after a release or expiry so
-- that epochs only grow. Times on the database's clock (now()), so nodes' clocks do not matter.
CREATE TABLE leases(
  session_id bytea PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
  owner bytea NOT NULL,                         -- node id
  epoch bigint NOT NULL CHECK (epoch >= 1),     -- +1 per claim: the fencing token
  expires_ms bigint NOT NULL                    -- ms since the Unix epoch
);
)sql"},
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kPostgresSchemaVersion),
              "one migration per schema version");

// ---- Statements -------------------------------------------------------------------------------------

/// Every statement the store runs after the open, prepared once per connection under its index.
/// Parameter types: 'b' bytea, 'i' int8, 't' text. Parameters and results travel in binary format.
enum Sql : int {
  kAssetExists,
  kAssetInsert,
  kAssetGet,
  kAssetLockForDelete,
  kAssetDeleteIfUnreferenced,
  kAssetLockShare,
  kSessionInsert,
  kSessionGet,
  kSessionList,
  kSessionLockForDelete,
  kSessionLockShare,
  kSessionDelete,
  kSessionExists,
  kSessionTouch,
  kLastRevision,
  kLastRevisionForUpdate,
  kJournalGet,
  kAppend,
  kCompact,
  kSnapshotGet,
  kSnapshotRevision,
  kSnapshotUpsert,
  kRefList,
  kRefInsert,
  kLeaseGet,
  kLeaseLock,
  kLeaseClaim,
  kLeaseRenew,
  kLeaseRelease,
  kSqlCount
};

struct StatementDef {
  Sql id;
  const char* types;
  const char* sql;
};

// The database's clock in ms since the Unix epoch: the transaction's start (now()), so every lease
// decision of one transaction sees one time.
#define NOW_MS "(extract(epoch FROM now()) * 1000)::int8"

constexpr StatementDef kStatements[] = {
    {kAssetExists, "t", "SELECT 1 FROM assets WHERE id = $1"},
    {kAssetInsert, "tbibi",
     "INSERT INTO assets(id, media_type, size, bytes, created_ms) VALUES($1, $2, $3, $4, $5) "
     "ON CONFLICT (id) DO NOTHING"},
    {kAssetGet, "t", "SELECT media_type, bytes FROM assets WHERE id = $1"},
    {kAssetLockForDelete, "t", "SELECT 1 FROM assets WHERE id = $1 FOR UPDATE"},
    // A statement of its own after the lock: in READ COMMITTED it sees every reference committed
    // before the lock was granted.
    {kAssetDeleteIfUnreferenced, "t",
     "DELETE FROM assets WHERE id = $1 AND NOT EXISTS(SELECT 1 FROM asset_refs WHERE asset_id = $1)"},
    {kAssetLockShare, "t", "SELECT 1 FROM assets WHERE id = $1 FOR KEY SHARE"},
    {kSessionInsert, "bbi",
     "INSERT INTO sessions(id, meta_json, created_ms, last_activity_ms) VALUES($1, $2, $3, $3) "
     "ON CONFLICT (id) DO NOTHING"},
    {kSessionGet, "b", "SELECT meta_json, created_ms, last_activity_ms, last_revision FROM sessions WHERE id = $1"},
    {kSessionList, "", "SELECT id, created_ms, last_revision, last_activity_ms FROM sessions ORDER BY created_ms, id"},
    {kSessionLockForDelete, "b", "SELECT 1 FROM sessions WHERE id = $1 FOR UPDATE"},
    {kSessionLockShare, "b", "SELECT 1 FROM sessions WHERE id = $1 FOR KEY SHARE"},
    {kSessionDelete, "b", "DELETE FROM sessions WHERE id = $1"},
    {kSessionExists, "b", "SELECT 1 FROM sessions WHERE id = $1"},
    {kSessionTouch, "bi", "UPDATE sessions SET last_activity_ms = $2 WHERE id = $1"},
    {kLastRevision, "b", "SELECT last_revision FROM sessions WHERE id = $1"},
    {kLastRevisionForUpdate, "b", "SELECT last_revision FROM sessions WHERE id = $1 FOR NO KEY UPDATE"},
    {kJournalGet, "b", "SELECT revision, edit_json, unix_ms FROM journal WHERE session_id = $1 ORDER BY revision"},
    // The compare-and-set: the UPDATE matches only while last_revision is still $2 (a concurrent
    // winner's committed row is re-checked and fails the condition), and the journal row is written
    // by the same statement, so both happen or neither.
    // The fence ($5 owner, $6 epoch; 0: unfenced) is part of the same condition. FOR SHARE makes a
    // concurrent claim (an UPDATE of the lease row) wait for this statement's commit, and this
    // statement re-check a lease row a claim committed meanwhile (READ COMMITTED re-evaluates a
    // locked row's condition on its newest version): a write never slips past the claim fencing it.
    {kAppend, "biibbi",
     "WITH s AS (UPDATE sessions SET last_revision = last_revision + 1, last_activity_ms = $3 "
     "WHERE id = $1 AND last_revision = $2 AND CASE WHEN $6 = 0 "
     "THEN NOT EXISTS(SELECT 1 FROM leases WHERE session_id = $1 AND expires_ms > " NOW_MS ") "
     "ELSE EXISTS(SELECT 1 FROM leases WHERE session_id = $1 AND owner = $5 AND epoch = $6 AND expires_ms > " NOW_MS " "
     "FOR SHARE) END RETURNING last_revision) "
     "INSERT INTO journal(session_id, revision, edit_json, unix_ms) SELECT $1, last_revision, $4, $3 FROM s "
     "RETURNING revision"},
    {kCompact, "bi", "DELETE FROM journal WHERE session_id = $1 AND revision <= $2"},
    {kSnapshotGet, "b", "SELECT revision, state_json, unix_ms FROM snapshots WHERE session_id = $1"},
    {kSnapshotRevision, "b", "SELECT revision FROM snapshots WHERE session_id = $1"},
    {kSnapshotUpsert, "bibi",
     "INSERT INTO snapshots(session_id, revision, state_json, unix_ms) VALUES($1, $2, $3, $4) "
     "ON CONFLICT (session_id) DO UPDATE SET revision = EXCLUDED.revision, state_json = EXCLUDED.state_json, "
     "unix_ms = EXCLUDED.unix_ms"},
    {kRefList, "b", "SELECT asset_id FROM asset_refs WHERE session_id = $1 ORDER BY asset_id COLLATE \"C\""},
    {kRefInsert, "bt", "INSERT INTO asset_refs(session_id, asset_id) VALUES($1, $2) ON CONFLICT DO NOTHING"},
    {kLeaseGet, "b", "SELECT owner, epoch, expires_ms, " NOW_MS " FROM leases WHERE session_id = $1"},
    // Inside putSnapshot / compactJournal: held until their commit, so a claim waits for them.
    {kLeaseLock, "b", "SELECT owner, epoch, expires_ms, " NOW_MS " FROM leases WHERE session_id = $1 FOR SHARE"},
    // One statement: the first claim inserts epoch 1; later ones take the row when it expired or is
    // ours already (a concurrent claim's row lock orders them; the loser re-checks the condition on
    // the winner's row and matches nothing).
    {kLeaseClaim, "bbi",
     "INSERT INTO leases(session_id, owner, epoch, expires_ms) SELECT id, $2, 1, " NOW_MS " + $3 FROM sessions "
     "WHERE id = $1 ON CONFLICT (session_id) DO UPDATE SET owner = EXCLUDED.owner, epoch = leases.epoch + 1, "
     "expires_ms = EXCLUDED.expires_ms WHERE leases.expires_ms <= " NOW_MS " OR leases.owner = EXCLUDED.owner "
     "RETURNING epoch, expires_ms, " NOW_MS},
    {kLeaseRenew, "bbii",
     "UPDATE leases SET expires_ms = " NOW_MS " + $4 WHERE session_id = $1 AND owner = $2 AND epoch = $3 "
     "RETURNING expires_ms, " NOW_MS},
    {kLeaseRelease, "bbi",
     "UPDATE leases SET expires_ms = " NOW_MS " WHERE session_id = $1 AND owner = $2 AND epoch = $3 AND expires_ms > " NOW_MS},
};
static_assert(std::size(kStatements) == kSqlCount, "one definition per statement");

constexpr bool statementsInOrder() {
  for (int i = 0; i < kSqlCount; ++i)
    if (kStatements[i].id != i) return false;
  return true;
}
static_assert(statementsInOrder(), "kStatements is indexed by Sql");

Oid oidFor(char type) {
  switch (type) {
    case 'b':
      return 17;  // bytea
    case 'i':
      return 20;  // int8
    default:
      return 25;  // text
  }
}

/// Up to 6 binary parameters of one statement; strings are not copied (they must outlive the call).
class Params {
 public:
  Params& bytes(std::string_view v) {
    FLEXI_ASSERT(n_ < 6, "more parameters than Params holds");
    values_[n_] = v.data() ? v.data() : "";
    lengths_[n_] = static_cast<int>(v.size());
    ++n_;
    return *this;
  }
  Params& int8(std::int64_t v) {
    FLEXI_ASSERT(n_ < 6, "more parameters than Params holds");
    ints_[n_] = htobe64(static_cast<std::uint64_t>(v));
    values_[n_] = reinterpret_cast<const char*>(&ints_[n_]);
    lengths_[n_] = 8;
    ++n_;
    return *this;
  }
  int size() const { return n_; }
  const char* const* values() const { return values_.data(); }
  const int* lengths() const { return lengths_.data(); }
  const int* formats() const { return kBinary.data(); }

 private:
  static constexpr std::array<int, 6> kBinary{1, 1, 1, 1, 1, 1};
  std::array<std::uint64_t, 6> ints_{};
  std::array<const char*, 6> values_{};
  std::array<int, 6> lengths_{};
  int n_ = 0;
};

/// A query's result (binary format), freed on destruction.
class Rows {
 public:
  explicit Rows(PGresult* r) : r_(r, &PQclear) {}
  int count() const { return PQntuples(r_.get()); }
  bool null(int row, int col) const { return PQgetisnull(r_.get(), row, col) != 0; }
  /// A binary integer column (int2, int4 or int8, big-endian).
  std::int64_t int64(int row, int col) const {
    const auto* p = reinterpret_cast<const unsigned char*>(PQgetvalue(r_.get(), row, col));
    const int n = PQgetlength(r_.get(), row, col);
    std::uint64_t v = (n > 0 && (p[0] & 0x80)) ? ~std::uint64_t{0} : 0;  // sign extension
    for (int i = 0; i < n; ++i) v = (v << 8) | p[i];
    return static_cast<std::int64_t>(v);
  }
  /// A bytea or text column, byte for byte.
  std::string bytes(int row, int col) const {
    return std::string(PQgetvalue(r_.get(), row, col), static_cast<std::size_t>(PQgetlength(r_.get(), row, col)));
  }
  /// Rows affected by an INSERT / UPDATE / DELETE.
  std::uint64_t affected() const { return std::strtoull(PQcmdTuples(r_.get()), nullptr, 10); }

 private:
  std::unique_ptr<PGresult, void (*)(PGresult*)> r_;
};

// ---- Errors -----------------------------------------------------------------------------------------

bool isConnectionLoss(const std::string& sqlstate) {
  // 08: connection exception; 57P01-57P03: the server is shutting down, crashed, or starting up.
  return sqlstate.rfind("08", 0) == 0 || sqlstate == "57P01" || sqlstate == "57P02" || sqlstate == "57P03";
}
bool isConflict(const std::string& sqlstate) { return sqlstate == "40001" || sqlstate == "40P01"; }

StatusCode codeForSqlState(const std::string& sqlstate) {
  if (sqlstate == "53100") return StatusCode::kStorageFull;  // disk_full
  // read_only_sql_transaction (a standby, default_transaction_read_only), the server shutting down
  // or starting up (57P01-57P03): for now, retry later.
  if (sqlstate == "25006" || sqlstate.rfind("57P0", 0) == 0) return StatusCode::kUnavailable;
  if (sqlstate.rfind("54", 0) == 0) return StatusCode::kResourceExhausted;
  if (sqlstate == "XX001" || sqlstate == "XX002") return StatusCode::kParseError;
  return StatusCode::kIoError;
}

// ---- Connections ------------------------------------------------------------------------------------

/// One libpq connection with its prepared statements. Used by one thread at a time (the pool hands
/// it out to one caller).
class PgConn {
 public:
  /// Connects and configures the session: synchronous_commit, isolation, timeout, search_path.
  static Expected<std::unique_ptr<PgConn>> connect(const std::string& conninfo, const PostgresStoreOptions& o,
                                                   const std::string& quoted_schema) {
    const std::string timeout = std::to_string(o.connect_timeout_s);
    // dbname last with expand_dbname: the conninfo's own settings override these defaults.
    // Dead peers: keepalives find a server that vanished while we wait for an answer (30 s idle, then
    // 3 probes 10 s apart), tcp_user_timeout one that stops acknowledging what we send (30 s).
    const char* keys[] = {"connect_timeout",
                          "application_name",
                          "keepalives",
                          "keepalives_idle",
                          "keepalives_interval",
                          "keepalives_count",
                          "tcp_user_timeout",
                          "dbname",
                          nullptr};
    const char* values[] = {timeout.c_str(), o.application_name.c_str(), "1",    "30", "10", "3",
                            "30000",         conninfo.c_str(),           nullptr};
    std::unique_ptr<PgConn> c(new PgConn(PQconnectdbParams(keys, values, /*expand_dbname=*/1)));
    if (!c->conn_) return ioError("connecting to PostgreSQL at " + describeConninfo(conninfo) + ": out of memory");
    if (PQstatus(c->conn_) != CONNECTION_OK)
      return unavailable("connecting to PostgreSQL at " + describeConninfo(conninfo) + ": " +
                         trimmed(PQerrorMessage(c->conn_)));
    // Notices (e.g. "schema already exists") would go to stderr by default.
    PQsetNoticeProcessor(
        c->conn_, [](void*, const char*) {}, nullptr);
    const std::string what = "configuring a connection to PostgreSQL at " + describeConninfo(conninfo);
    if (PQserverVersion(c->conn_) < kMinServerVersion)
      return failedPrecondition(what + ": server version " + std::to_string(PQserverVersion(c->conn_)) +
                                " is older than 11, which the store needs");
    // Durability rests on synchronous_commit = on: set explicitly, whatever the server's, role's or
    // database's default (or the conninfo's options) say, then read back.
    std::string setup =
        "SET synchronous_commit = on; SET default_transaction_isolation = 'read committed'; "
        "SET statement_timeout = " +
        std::to_string(o.statement_timeout_ms) + "; SET search_path TO " + quoted_schema;
    FLEXI_RETURN_IF_ERROR(c->command(setup.c_str(), what));
    FLEXI_ASSIGN_OR_RETURN(const std::string sync, c->show("synchronous_commit", what));
    if (sync != "on") return ioError(what + ": synchronous_commit is '" + sync + "' after SET synchronous_commit = on");
    return c;
  }

  PgConn(const PgConn&) = delete;
  PgConn& operator=(const PgConn&) = delete;
  ~PgConn() {
    if (conn_) PQfinish(conn_);
  }

  PGconn* handle() const { return conn_; }

  /// Runs a prepared statement (preparing it on first use); binary parameters and results.
  Expected<Rows> run(Sql sql, const Params& params, std::string_view what) {
    startStatement();
    const StatementDef& def = kStatements[sql];
    const std::string name = "flexi_" + std::to_string(sql);
    if (!prepared_[sql]) {
      const int n = static_cast<int>(std::strlen(def.types));
      std::array<Oid, 6> types{};
      for (int i = 0; i < n; ++i) types[static_cast<std::size_t>(i)] = oidFor(def.types[i]);
      PGresult* r = PQprepare(conn_, name.c_str(), def.sql, n, types.data());
      if (PQresultStatus(r) != PGRES_COMMAND_OK) return fail(r, what);
      PQclear(r);
      prepared_[sql] = true;
    }
    PGresult* r = PQexecPrepared(conn_, name.c_str(), params.size(), params.values(), params.lengths(),
                                 params.formats(), /*resultFormat=*/1);
    const ExecStatusType st = PQresultStatus(r);
    if (st != PGRES_TUPLES_OK && st != PGRES_COMMAND_OK) return fail(r, what);
    return Rows(r);
  }

  /// Runs SQL text without parameters (possibly several statements): BEGIN, COMMIT, SET, DDL.
  Status command(const char* sql, std::string_view what) {
    startStatement();
    PGresult* r = PQexec(conn_, sql);
    const ExecStatusType st = PQresultStatus(r);
    if (st != PGRES_COMMAND_OK && st != PGRES_TUPLES_OK) return fail(r, what);
    PQclear(r);
    return Status::ok();
  }

  /// Runs SQL text with text-format parameters; the result in text format (schema queries at open).
  Expected<std::vector<std::string>> queryColumn(const char* sql, const std::vector<std::string>& params,
                                                 std::string_view what) {
    startStatement();
    std::vector<const char*> values;
    for (const std::string& p : params) values.push_back(p.c_str());
    PGresult* r = PQexecParams(conn_, sql, static_cast<int>(values.size()), nullptr, values.data(), nullptr, nullptr,
                               /*resultFormat=*/0);
    if (PQresultStatus(r) != PGRES_TUPLES_OK) return fail(r, what);
    std::vector<std::string> out;
    for (int i = 0; i < PQntuples(r); ++i) out.emplace_back(PQgetisnull(r, i, 0) ? "" : PQgetvalue(r, i, 0));
    PQclear(r);
    return out;
  }

  Expected<std::string> show(const char* setting, std::string_view what) {
    const std::string sql = std::string("SHOW ") + setting;
    FLEXI_ASSIGN_OR_RETURN(const std::vector<std::string> rows, queryColumn(sql.c_str(), {}, what));
    if (rows.size() != 1) return ioError(std::string(what) + ": SHOW " + setting + " returned no row");
    return rows[0];
  }

  /// True when the connection broke (the server went away, a network failure): it must not be reused.
  bool broken() const { return PQstatus(conn_) != CONNECTION_OK; }
  /// True when the last failure broke the connection or came from a server going away.
  /// A failure without a SQLSTATE is libpq's own (the server sends one with every error): the
  /// connection, e.g. "server closed the connection unexpectedly" found while the status still
  /// reads CONNECTION_OK.
  bool lost() const { return broken() || client_side_failure_ || isConnectionLoss(last_sqlstate_); }
  /// SQLSTATE of the last failed statement ("" when it succeeded or none was known).
  const std::string& lastSqlState() const { return last_sqlstate_; }

  /// Before a pooled connection is reused: an idle connection has nothing to read (no LISTEN, no
  /// query in flight), so anything readable is the server's goodbye (a FATAL error, EOF) after a
  /// restart, pg_terminate_backend or an idle timeout. Then it is not reused.
  bool usableAfterIdle() const {
    if (broken() || PQtransactionStatus(conn_) != PQTRANS_IDLE) return false;
    pollfd p{PQsocket(conn_), POLLIN, 0};
    return ::poll(&p, 1, 0) == 0;
  }

 private:
  explicit PgConn(PGconn* conn) : conn_(conn) {}

  /// The Status of a failed statement: what was being done, PostgreSQL's message, the SQLSTATE.
  Status fail(PGresult* r, std::string_view what) {
    const char* state = r ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
    last_sqlstate_ = state ? state : "";
    client_side_failure_ = state == nullptr;
    std::string msg = trimmed(r && PQresultErrorMessage(r)[0] ? PQresultErrorMessage(r) : PQerrorMessage(conn_));
    if (r) PQclear(r);
    std::string out(what);
    if (lost()) {
      out += ": connection to PostgreSQL lost (" + msg + "); a write in flight may or may not have been committed";
      return unavailable(std::move(out));
    }
    out += ": " + msg;
    if (!last_sqlstate_.empty()) out += " (SQLSTATE " + last_sqlstate_ + ")";
    return {codeForSqlState(last_sqlstate_), std::move(out)};
  }

  void startStatement() {
    last_sqlstate_.clear();
    client_side_failure_ = false;
  }

  PGconn* conn_;
  std::bitset<kSqlCount> prepared_;
  std::string last_sqlstate_;
  bool client_side_failure_ = false;  // the last failure had no SQLSTATE (see lost())
};

bool isOk(const Status& s) { return s.isOk(); }
template <typename T>
bool isOk(const Expected<T>& e) {
  return e.hasValue();
}

// ---- Migrations -------------------------------------------------------------------------------------

/// Creates or migrates `schema` (see the header's "Schema migrations"), in one transaction holding
/// the migration's advisory lock.
Status migrate(PgConn& c, const std::string& schema, const std::string& quoted_schema) {
  const std::string what = "migrating the FlexiStickers schema " + quoteId(schema);
  FLEXI_RETURN_IF_ERROR(c.command("BEGIN", what));
  auto body = [&]() -> Status {
    FLEXI_RETURN_IF_ERROR(c.queryColumn("SELECT pg_advisory_xact_lock($1::int4, hashtext($2::text))::text",
                                        {std::to_string(kPostgresAdvisoryLockClass), schema}, what)
                              .status());
    FLEXI_ASSIGN_OR_RETURN(const auto nsp,
                           c.queryColumn("SELECT nspname FROM pg_namespace WHERE nspname = $1", {schema}, what));
    if (nsp.empty()) {
      // Only when missing: CREATE SCHEMA IF NOT EXISTS would need the CREATE privilege even then.
      FLEXI_RETURN_IF_ERROR(c.command(("CREATE SCHEMA " + quoted_schema).c_str(), what));
      FLEXI_RETURN_IF_ERROR(c.command(("SET LOCAL search_path TO " + quoted_schema).c_str(), what));
    }
    FLEXI_ASSIGN_OR_RETURN(
        const auto tables,
        c.queryColumn("SELECT c.relname FROM pg_class c JOIN pg_namespace n ON n.oid = c.relnamespace "
                      "WHERE n.nspname = $1 AND c.relkind IN ('r', 'p', 'v', 'm', 'f')",
                      {schema}, what));
    const bool has_migrations = std::find(tables.begin(), tables.end(), "schema_migrations") != tables.end();
    if (!has_migrations) {
      if (!tables.empty())
        return failedPrecondition("schema " + quoteId(schema) + " has tables (" + tables.front() +
                                  ", ...) but no schema_migrations: not a FlexiStickers store; refusing to modify it");
      FLEXI_RETURN_IF_ERROR(
          c.command("CREATE TABLE schema_migrations(version integer PRIMARY KEY, name text NOT NULL, "
                    "applied_at timestamptz NOT NULL DEFAULT now())",
                    what));
    }
    FLEXI_ASSIGN_OR_RETURN(
        const auto versions,
        c.queryColumn("SELECT coalesce(max(version), 0)::text || ' ' || count(*)::text FROM schema_migrations", {},
                      what));
    long long current = 0, count = 0;
    if (versions.size() != 1 || std::sscanf(versions[0].c_str(), "%lld %lld", &current, &count) != 2)
      return ioError(what + ": unreadable schema_migrations");
    if (current > kPostgresSchemaVersion)
      return failedPrecondition("schema " + quoteId(schema) + " has schema version " + std::to_string(current) +
                                ", newer than this build supports (" + std::to_string(kPostgresSchemaVersion) +
                                "); run a newer FlexiStickers or use another schema");
    if (count != current)
      return failedPrecondition("schema " + quoteId(schema) + ": schema_migrations holds " + std::to_string(count) +
                                " versions up to " + std::to_string(current) + " (a gap); refusing to migrate it");
    for (const Migration& m : kMigrations) {
      if (m.version <= current) continue;
      const std::string step = what + " to version " + std::to_string(m.version);
      FLEXI_RETURN_IF_ERROR(c.command(m.sql, step));
      FLEXI_RETURN_IF_ERROR(c.queryColumn("INSERT INTO schema_migrations(version, name) VALUES($1::int4, $2) "
                                          "RETURNING version::text",
                                          {std::to_string(m.version), m.name}, step)
                                .status());
    }
    return Status::ok();
  };
  Status st = body();
  if (!st) {
    if (!c.broken()) (void)c.command("ROLLBACK", what);
    return st;
  }
  return c.command("COMMIT", what);
}

// ---- The store --------------------------------------------------------------------------------------

class PostgresStore final : public SessionStore {
 public:
  PostgresStore(std::string conninfo, const PostgresStoreOptions& options, std::string quoted_schema,
                std::unique_ptr<PgConn> first)
      : conninfo_(std::move(conninfo)), options_(options), quoted_schema_(std::move(quoted_schema)) {
    idle_.push_back(std::move(first));
    open_ = 1;
  }

  Expected<std::string> putAsset(std::string_view bytes, std::string_view media_type) override {
    FLEXI_RETURN_IF_ERROR(checkPutAsset(bytes, media_type, options_.max_asset_bytes));
    std::string id = sha256Hex(bytes);
    const std::string what = "storing asset " + id;
    // Stored already: nothing to send (the bytes may be hundreds of MB).
    FLEXI_ASSIGN_OR_RETURN(const bool stored, statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Expected<bool> {
                             FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kAssetExists, Params().bytes(id), what));
                             return r.count() > 0;
                           }));
    if (stored) return id;
    // ON CONFLICT DO NOTHING: a racing put of the same bytes, or a retry after a lost connection,
    // is harmless. A deletion of these bytes in flight makes the insert wait for its outcome.
    FLEXI_RETURN_IF_ERROR(statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Status {
      return c
          .run(kAssetInsert,
               Params()
                   .bytes(id)
                   .bytes(media_type)
                   .int8(static_cast<std::int64_t>(bytes.size()))
                   .bytes(bytes)
                   .int8(nowMs()),
               what)
          .status();
    }));
    return id;
  }

  Expected<Asset> getAsset(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkAssetId(id));
    const std::string what = "reading asset " + id;
    return statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Expected<Asset> {
      FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kAssetGet, Params().bytes(id), what));
      if (r.count() == 0) return notFound("no asset " + id);
      return Asset{id, r.bytes(0, 0), r.bytes(0, 1)};
    });
  }

  bool hasAsset(const std::string& id) override {
    if (!checkAssetId(id)) return false;
    const std::string what = "looking up asset " + id;
    Expected<bool> found = statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Expected<bool> {
      FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kAssetExists, Params().bytes(id), what));
      return r.count() > 0;
    });
    return found && *found;
  }

  Status createSession(const std::string& id, std::string_view meta_json) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    FLEXI_RETURN_IF_ERROR(checkJsonSize(meta_json, options_.max_json_bytes, "meta_json"));
    const std::string what = "creating session " + quoteId(id);
    // Not retried after a lost connection: a committed first try would make the retry "exists".
    return statement(what, /*retry_lost=*/false, [&](PgConn& c) -> Status {
      FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSessionInsert, Params().bytes(id).bytes(meta_json).int8(nowMs()), what));
      if (r.affected() == 0) return failedPrecondition("session " + quoteId(id) + " already exists");
      return Status::ok();
    });
  }

  Expected<SessionRecord> loadSession(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    const std::string what = "loading session " + quoteId(id);
    // One REPEATABLE READ transaction: session row, journal and snapshot from one committed state.
    return transaction(what, /*read_only=*/true, /*retry_lost=*/true, [&](PgConn& c) -> Expected<SessionRecord> {
      SessionRecord rec;
      {
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSessionGet, Params().bytes(id), what));
        if (r.count() == 0) return notFound("no session " + quoteId(id));
        rec.id = id;
        rec.meta_json = r.bytes(0, 0);
        rec.created_ms = r.int64(0, 1);
        rec.last_activity_ms = r.int64(0, 2);
        rec.last_revision = static_cast<std::uint64_t>(r.int64(0, 3));
      }
      {
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kJournalGet, Params().bytes(id), what));
        rec.journal.reserve(static_cast<std::size_t>(r.count()));
        for (int i = 0; i < r.count(); ++i)
          rec.journal.push_back({static_cast<std::uint64_t>(r.int64(i, 0)), r.bytes(i, 1), r.int64(i, 2)});
      }
      {
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSnapshotGet, Params().bytes(id), what));
        if (r.count() > 0)
          rec.snapshot = SessionSnapshot{static_cast<std::uint64_t>(r.int64(0, 0)), r.bytes(0, 1), r.int64(0, 2)};
      }
      return rec;
    });
  }

  Expected<std::vector<SessionSummary>> listSessions() override {
    const std::string what = "listing sessions";
    return statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Expected<std::vector<SessionSummary>> {
      FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSessionList, Params(), what));
      std::vector<SessionSummary> out;
      out.reserve(static_cast<std::size_t>(r.count()));
      for (int i = 0; i < r.count(); ++i)
        out.push_back({r.bytes(i, 0), r.int64(i, 1), static_cast<std::uint64_t>(r.int64(i, 2)), r.int64(i, 3)});
      return out;
    });
  }

  Status deleteSession(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    const std::string what = "deleting session " + quoteId(id);
    return transaction(what, /*read_only=*/false, /*retry_lost=*/false, [&](PgConn& c) -> Status {
      // The session row first: no reference can be added to it from here on, so the list below is
      // complete.
      {
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSessionLockForDelete, Params().bytes(id), what));
        if (r.count() == 0) return notFound("no session " + quoteId(id));
      }
      std::vector<std::string> referenced;  // sorted: asset rows are locked in id order everywhere
      {
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kRefList, Params().bytes(id), what));
        for (int i = 0; i < r.count(); ++i) referenced.push_back(r.bytes(i, 0));
      }
      // The journal, snapshot and reference rows go with it (ON DELETE CASCADE).
      FLEXI_RETURN_IF_ERROR(c.run(kSessionDelete, Params().bytes(id), what).status());
      for (const std::string& asset_id : referenced) {
        // Lock, then decide in a new statement: an addAssetRefs holding the row (FOR KEY SHARE) has
        // committed its reference by the time the lock is granted, and the DELETE's snapshot sees it.
        FLEXI_RETURN_IF_ERROR(c.run(kAssetLockForDelete, Params().bytes(asset_id), what).status());
        FLEXI_RETURN_IF_ERROR(c.run(kAssetDeleteIfUnreferenced, Params().bytes(asset_id), what).status());
      }
      return Status::ok();
    });
  }

  Status touch(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    const std::string what = "touching session " + quoteId(id);
    return statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Status {
      FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSessionTouch, Params().bytes(id).int8(nowMs()), what));
      if (r.affected() == 0) return notFound("no session " + quoteId(id));
      return Status::ok();
    });
  }
  Status checkWritable() override {
    // A transaction id is only given to a transaction that may write: refused by a standby, a
    // read-only server (default_transaction_read_only) and a lost connection alike.
    const std::string what = "checking that the store can write to PostgreSQL";
    return transaction(what, /*read_only=*/false, /*retry_lost=*/true, [&](PgConn& c) -> Status {
      return c.command("SELECT txid_current()", what);
    });
  }


  Status addAssetRefs(const std::string& session_id, const std::vector<std::string>& asset_ids) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    for (const std::string& asset_id : asset_ids) FLEXI_RETURN_IF_ERROR(checkAssetId(asset_id));
    std::vector<std::string> sorted = asset_ids;  // lock order: by id, like deleteSession
    std::sort(sorted.begin(), sorted.end());
    sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
    const std::string what = "recording the assets of session " + quoteId(session_id);
    // Idempotent (ON CONFLICT DO NOTHING), so a retry after a lost connection is harmless.
    return transaction(what, /*read_only=*/false, /*retry_lost=*/true, [&](PgConn& c) -> Status {
      {
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSessionLockShare, Params().bytes(session_id), what));
        if (r.count() == 0) return notFound("no session " + quoteId(session_id));
      }
      for (const std::string& asset_id : sorted) {
        // Held until the commit: a deleteSession collecting this asset waits for us (FOR UPDATE), or
        // went first and the row is gone.
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kAssetLockShare, Params().bytes(asset_id), what));
        if (r.count() == 0)
          return notFound("no asset " + asset_id + " (never stored, or deleted with its last session)");
      }
      for (const std::string& asset_id : sorted)
        FLEXI_RETURN_IF_ERROR(c.run(kRefInsert, Params().bytes(session_id).bytes(asset_id), what).status());
      return Status::ok();
    });
  }

  Expected<std::vector<std::string>> assetRefs(const std::string& session_id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    const std::string what = "listing the assets of session " + quoteId(session_id);
    return transaction(what, /*read_only=*/true, /*retry_lost=*/true,
                       [&](PgConn& c) -> Expected<std::vector<std::string>> {
                         {
                           FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSessionExists, Params().bytes(session_id), what));
                           if (r.count() == 0) return notFound("no session " + quoteId(session_id));
                         }
                         FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kRefList, Params().bytes(session_id), what));
                         std::vector<std::string> out;
                         for (int i = 0; i < r.count(); ++i) out.push_back(r.bytes(i, 0));
                         return out;
                       });
  }

  Expected<std::uint64_t> append(const std::string& session_id, std::uint64_t expected_revision,
                                 std::string_view edit_json, const LeaseFence& fence = {}) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkJsonSize(edit_json, options_.max_json_bytes, "edit_json"));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    if (expected_revision >= kMaxRevision) return invalidArgument("expected revision out of range");
    const std::string what = "appending to session " + quoteId(session_id);
    // One statement, so one transaction; not retried after a lost connection (it may have committed).
    return statement(what, /*retry_lost=*/false, [&](PgConn& c) -> Expected<std::uint64_t> {
      Expected<Rows> r = c.run(
          kAppend,
          Params()
              .bytes(session_id)
              .int8(static_cast<std::int64_t>(expected_revision))
              .int8(nowMs())
              .bytes(edit_json)
              .bytes(fence.owner)
              .int8(static_cast<std::int64_t>(fence.epoch)),
          what);
      if (!r && c.lastSqlState() != "23505") return r.status();  // 23505: a journal row exists (see below)
      // synchronous_commit = on: the statement's commit is flushed to the WAL when it returns.
      if (r && r->count() == 1) return static_cast<std::uint64_t>(r->int64(0, 0));
      // Nothing written: an unknown session or another revision (or, defensively, a journal row at
      // the new revision already: the primary key refused it).
      FLEXI_ASSIGN_OR_RETURN(Rows cur, c.run(kLastRevision, Params().bytes(session_id), what));
      if (cur.count() == 0) return notFound("no session " + quoteId(session_id));
      FLEXI_RETURN_IF_ERROR(checkLease(c, kLeaseGet, session_id, fence, what));  // the fence refused it
      return failedPrecondition("session " + quoteId(session_id) + ": expected revision " +
                                std::to_string(expected_revision) + " but the current revision is " +
                                std::to_string(cur.int64(0, 0)));
    });
  }

  Status putSnapshot(const std::string& session_id, std::uint64_t revision, std::string_view state_json,
                     const LeaseFence& fence = {}) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkJsonSize(state_json, options_.max_json_bytes, "state_json"));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    const std::string what = "storing a snapshot of session " + quoteId(session_id);
    // Putting the same snapshot twice leaves the same state: a retry after a lost connection is harmless.
    return transaction(what, /*read_only=*/false, /*retry_lost=*/true, [&](PgConn& c) -> Status {
      FLEXI_ASSIGN_OR_RETURN(const std::uint64_t current, lockedLastRevision(c, session_id, what));
      FLEXI_RETURN_IF_ERROR(checkLease(c, kLeaseLock, session_id, fence, what));
      if (revision == 0 || revision > current)
        return failedPrecondition("snapshot of session " + quoteId(session_id) + " at revision " +
                                  std::to_string(revision) + ": the journal holds revisions 1.." +
                                  std::to_string(current));
      {
        FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kSnapshotRevision, Params().bytes(session_id), what));
        if (r.count() > 0 && static_cast<std::uint64_t>(r.int64(0, 0)) > revision)
          return failedPrecondition("snapshot of session " + quoteId(session_id) + " at revision " +
                                    std::to_string(revision) + " is older than the stored one (revision " +
                                    std::to_string(r.int64(0, 0)) + ")");
      }
      const std::int64_t now = nowMs();
      FLEXI_RETURN_IF_ERROR(
          c.run(kSnapshotUpsert,
                Params().bytes(session_id).int8(static_cast<std::int64_t>(revision)).bytes(state_json).int8(now), what)
              .status());
      return c.run(kSessionTouch, Params().bytes(session_id).int8(now), what).status();
    });
  }

  Expected<std::uint64_t> compactJournal(const std::string& session_id, std::uint64_t through_revision,
                                         const LeaseFence& fence = {}) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    if (through_revision >= kMaxRevision) return invalidArgument("compaction revision out of range");
    const std::string what = "compacting the journal of session " + quoteId(session_id);
    // Not retried after a lost connection: the count of a committed first try would be lost.
    return transaction(what, /*read_only=*/false, /*retry_lost=*/false, [&](PgConn& c) -> Expected<std::uint64_t> {
      // The session row's lock orders us with putSnapshot: the snapshot cannot change under the check.
      FLEXI_RETURN_IF_ERROR(lockedLastRevision(c, session_id, what).status());  // kNotFound
      FLEXI_RETURN_IF_ERROR(checkLease(c, kLeaseLock, session_id, fence, what));
      if (through_revision == 0) return std::uint64_t{0};
      FLEXI_ASSIGN_OR_RETURN(Rows snap, c.run(kSnapshotRevision, Params().bytes(session_id), what));
      if (snap.count() == 0)
        return failedPrecondition("journal of session " + quoteId(session_id) + " compacted through revision " +
                                  std::to_string(through_revision) + ": there is no snapshot to cover it");
      if (static_cast<std::uint64_t>(snap.int64(0, 0)) < through_revision)
        return failedPrecondition("journal of session " + quoteId(session_id) + " compacted through revision " +
                                  std::to_string(through_revision) + ": the snapshot covers only revisions up to " +
                                  std::to_string(snap.int64(0, 0)));
      FLEXI_ASSIGN_OR_RETURN(
          Rows del,
          c.run(kCompact, Params().bytes(session_id).int8(static_cast<std::int64_t>(through_revision)), what));
      return del.affected();
    });
  }

  Expected<SessionLease> claimLease(const std::string& session_id, const std::string& node_id,
                                    std::chrono::milliseconds ttl) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkLeaseArgs(node_id, ttl));
    const std::string what = "claiming the lease of session " + quoteId(session_id);
    // Not retried after a lost connection: a committed first try would make the second see its own
    // lease and claim it again (harmless: a higher epoch for the same node), but report it once.
    return statement(what, /*retry_lost=*/false, [&](PgConn& c) -> Expected<SessionLease> {
      Expected<Rows> r = c.run(kLeaseClaim, Params().bytes(session_id).bytes(node_id).int8(ttl.count()), what);
      if (!r && c.lastSqlState() == "23503") return notFound("no session " + quoteId(session_id));  // deleted meanwhile
      if (!r) return r.status();
      if (r->count() == 1)
        return SessionLease{node_id, static_cast<std::uint64_t>(r->int64(0, 0)), r->int64(0, 1), r->int64(0, 2)};
      FLEXI_ASSIGN_OR_RETURN(Rows cur, c.run(kSessionExists, Params().bytes(session_id), what));
      if (cur.count() == 0) return notFound("no session " + quoteId(session_id));
      FLEXI_ASSIGN_OR_RETURN(const auto lease, leaseRow(c, kLeaseGet, session_id, what));
      return leaseRefusal(session_id, LeaseFence{}, lease.first, lease.second);
    });
  }

  Expected<SessionLease> renewLease(const std::string& session_id, const LeaseFence& fence,
                                    std::chrono::milliseconds ttl) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkLeaseArgs(fence.owner, ttl));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    const std::string what = "renewing the lease of session " + quoteId(session_id);
    // Renewing twice is renewing: retried after a lost connection.
    return statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Expected<SessionLease> {
      FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kLeaseRenew,
                                           Params()
                                               .bytes(session_id)
                                               .bytes(fence.owner)
                                               .int8(static_cast<std::int64_t>(fence.epoch))
                                               .int8(ttl.count()),
                                           what));
      if (r.count() == 1) return SessionLease{fence.owner, fence.epoch, r.int64(0, 0), r.int64(0, 1)};
      FLEXI_ASSIGN_OR_RETURN(Rows cur, c.run(kSessionExists, Params().bytes(session_id), what));
      if (cur.count() == 0) return notFound("no session " + quoteId(session_id));
      FLEXI_ASSIGN_OR_RETURN(const auto lease, leaseRow(c, kLeaseGet, session_id, what));
      return leaseRefusal(session_id, fence, lease.first, lease.second);
    });
  }

  Status releaseLease(const std::string& session_id, const LeaseFence& fence) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    const std::string what = "releasing the lease of session " + quoteId(session_id);
    return statement(what, /*retry_lost=*/true, [&](PgConn& c) -> Status {
      FLEXI_ASSIGN_OR_RETURN(
          Rows r, c.run(kLeaseRelease,
                        Params().bytes(session_id).bytes(fence.owner).int8(static_cast<std::int64_t>(fence.epoch)),
                        what));
      if (r.affected() > 0) return Status::ok();
      FLEXI_ASSIGN_OR_RETURN(Rows cur, c.run(kSessionExists, Params().bytes(session_id), what));
      if (cur.count() == 0) return notFound("no session " + quoteId(session_id));
      return Status::ok();  // lost or expired already: nothing to give up
    });
  }

  Expected<std::optional<SessionLease>> currentLease(const std::string& session_id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    const std::string what = "reading the lease of session " + quoteId(session_id);
    return transaction(what, /*read_only=*/true, /*retry_lost=*/true,
                       [&](PgConn& c) -> Expected<std::optional<SessionLease>> {
                         FLEXI_ASSIGN_OR_RETURN(Rows cur, c.run(kSessionExists, Params().bytes(session_id), what));
                         if (cur.count() == 0) return notFound("no session " + quoteId(session_id));
                         FLEXI_ASSIGN_OR_RETURN(const auto lease, leaseRow(c, kLeaseGet, session_id, what));
                         return lease.first;
                       });
  }

 private:
  // ---- The pool -------------------------------------------------------------------------------------

  /// A connection borrowed from the pool; returned when the lease goes away (dropped when broken).
  class Lease {
   public:
    Lease(PostgresStore* store, std::unique_ptr<PgConn> conn) : store_(store), conn_(std::move(conn)) {}
    Lease(Lease&& o) noexcept : store_(o.store_), conn_(std::move(o.conn_)) {}
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    ~Lease() {
      if (conn_) store_->release(std::move(conn_));
    }
    PgConn& conn() { return *conn_; }

   private:
    PostgresStore* store_;
    std::unique_ptr<PgConn> conn_;
  };

  Expected<Lease> acquire(std::string_view what) {
    std::vector<std::unique_ptr<PgConn>> dead;  // closed after the pool lock is released
    std::unique_lock lock(pool_mu_);
    pool_cv_.wait(lock, [&] { return !idle_.empty() || open_ < options_.pool_size; });
    while (!idle_.empty()) {
      std::unique_ptr<PgConn> conn = std::move(idle_.back());
      idle_.pop_back();
      if (conn->usableAfterIdle()) return Lease(this, std::move(conn));
      dead.push_back(std::move(conn));  // the server closed it (restart, terminate): replace it
      --open_;
    }
    ++open_;  // reserve the slot, connect without holding the pool lock
    lock.unlock();
    dead.clear();
    Expected<std::unique_ptr<PgConn>> conn = PgConn::connect(conninfo_, options_, quoted_schema_);
    if (!conn) {
      lock.lock();
      --open_;
      pool_cv_.notify_one();
      return Status(conn.status().code(), std::string(what) + ": " + conn.status().message());
    }
    return Lease(this, std::move(conn).value());
  }

  void release(std::unique_ptr<PgConn> conn) {
    if (conn->broken() || PQtransactionStatus(conn->handle()) != PQTRANS_IDLE) {
      conn.reset();  // PQfinish outside the pool lock
      std::lock_guard lock(pool_mu_);
      --open_;
    } else {
      std::lock_guard lock(pool_mu_);
      idle_.push_back(std::move(conn));
    }
    pool_cv_.notify_one();
  }

  // ---- Running statements ---------------------------------------------------------------------------

  /// Runs `body` (one statement, autocommit) on a pooled connection. Retried on a deadlock or
  /// serialization failure (nothing was committed), and once on a lost connection when `retry_lost`
  /// (reads and idempotent writes).
  template <typename F>
  std::invoke_result_t<F, PgConn&> statement(std::string_view what, bool retry_lost, F&& body) {
    using R = std::invoke_result_t<F, PgConn&>;
    for (int attempt = 0;; ++attempt) {
      Expected<Lease> lease = acquire(what);
      if (!lease) return R(lease.status());
      PgConn& c = lease->conn();
      R r = body(c);
      if (isOk(r)) return r;
      if (attempt < kMaxConflictRetries && isConflict(c.lastSqlState())) continue;
      if (attempt == 0 && retry_lost && c.lost()) continue;
      return r;
    }
  }

  /// Runs `body` in one transaction (REPEATABLE READ READ ONLY when `read_only`, else READ
  /// COMMITTED) and commits it when it succeeded, else rolls it back. Retries as statement() does.
  template <typename F>
  std::invoke_result_t<F, PgConn&> transaction(std::string_view what, bool read_only, bool retry_lost, F&& body) {
    using R = std::invoke_result_t<F, PgConn&>;
    for (int attempt = 0;; ++attempt) {
      Expected<Lease> lease = acquire(what);
      if (!lease) return R(lease.status());
      PgConn& c = lease->conn();
      auto retry = [&] {
        return (attempt < kMaxConflictRetries && isConflict(c.lastSqlState())) ||
               (attempt == 0 && retry_lost && c.lost());
      };
      Status begun = c.command(read_only ? "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY" : "BEGIN", what);
      if (!begun) {
        // Nothing was done yet: a connection found dead at BEGIN is retried whatever the call.
        if (retry() || (attempt == 0 && c.lost())) continue;
        return R(begun);
      }
      R r = body(c);
      if (!isOk(r)) {
        const bool again = retry();
        if (!c.broken()) (void)c.command("ROLLBACK", what);
        if (again) continue;
        return r;
      }
      // synchronous_commit = on: COMMIT returns once the commit record is flushed to disk.
      Status committed = c.command("COMMIT", what);
      if (committed) return r;
      if (retry()) continue;
      return R(committed);
    }
  }

  /// The session's lease row (nullopt: never claimed) and the database's clock, by `sql` (kLeaseGet,
  /// or kLeaseLock inside a write transaction).
  Expected<std::pair<std::optional<SessionLease>, std::int64_t>> leaseRow(PgConn& c, Sql sql,
                                                                          const std::string& session_id,
                                                                          std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(sql, Params().bytes(session_id), what));
    if (r.count() == 0) {
      // No row: the time matters only for messages.
      return std::pair<std::optional<SessionLease>, std::int64_t>(std::nullopt, nowMs());
    }
    SessionLease lease{r.bytes(0, 0), static_cast<std::uint64_t>(r.int64(0, 1)), r.int64(0, 2), r.int64(0, 3)};
    return std::pair<std::optional<SessionLease>, std::int64_t>(lease, r.int64(0, 3));
  }

  /// The fence check of a write (session_store.h "Ownership"): OK, or the lease refusal.
  Status checkLease(PgConn& c, Sql sql, const std::string& session_id, const LeaseFence& fence,
                    std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(const auto lease, leaseRow(c, sql, session_id, what));
    if (fenceAdmits(fence, lease.first, lease.second)) return Status::ok();
    return leaseRefusal(session_id, fence, lease.first, lease.second);
  }

  /// The session's last revision, locking its row until the transaction ends; kNotFound.
  Expected<std::uint64_t> lockedLastRevision(PgConn& c, const std::string& session_id, std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(Rows r, c.run(kLastRevisionForUpdate, Params().bytes(session_id), what));
    if (r.count() == 0) return notFound("no session " + quoteId(session_id));
    return static_cast<std::uint64_t>(r.int64(0, 0));
  }

  const std::string conninfo_;
  const PostgresStoreOptions options_;
  const std::string quoted_schema_;

  std::mutex pool_mu_;
  std::condition_variable pool_cv_;
  std::vector<std::unique_ptr<PgConn>> idle_;
  int open_ = 0;  // leased + idle
};

}  // namespace

std::string describeConninfo(const std::string& conninfo) {
  char* err = nullptr;
  PQconninfoOption* opts = PQconninfoParse(conninfo.c_str(), &err);
  if (!opts) {
    if (err) PQfreemem(err);
    // Unparseable: at least never print a password (user:password@host, password=...).
    std::string out = conninfo;
    const std::size_t scheme = out.find("://");
    const std::size_t at = out.find('@');
    if (scheme != std::string::npos && at != std::string::npos && at > scheme) {
      const std::size_t colon = out.find(':', scheme + 3);
      if (colon != std::string::npos && colon < at) out.erase(colon, at - colon);
    }
    const std::size_t pw = out.find("password=");
    if (pw != std::string::npos) out = out.substr(0, pw) + "password=...";
    return out;
  }
  // A fixed order, whatever libpq's: where, then who.
  std::string out;
  for (const char* key : {"host", "hostaddr", "port", "dbname", "user", "sslmode"}) {
    for (PQconninfoOption* o = opts; o->keyword; ++o) {
      if (std::strcmp(o->keyword, key) != 0 || !o->val || !*o->val) continue;
      if (!out.empty()) out += ' ';
      out += std::string(key) + "=" + o->val;
    }
  }
  PQconninfoFree(opts);
  return out.empty() ? std::string("(libpq defaults)") : out;
}

Expected<std::unique_ptr<SessionStore>> openPostgresStore(const std::string& conninfo,
                                                          const PostgresStoreOptions& options) {
  if (options.pool_size < 1) return invalidArgument("openPostgresStore: pool_size < 1");
  if (options.connect_timeout_s < 0) return invalidArgument("openPostgresStore: connect_timeout_s < 0");
  if (options.statement_timeout_ms < 0) return invalidArgument("openPostgresStore: statement_timeout_ms < 0");
  if (options.max_asset_bytes == 0 || options.max_json_bytes == 0)
    return invalidArgument("openPostgresStore: max_asset_bytes and max_json_bytes must be > 0");
  if (options.max_asset_bytes > kMaxValueBytes || options.max_json_bytes > kMaxValueBytes)
    return invalidArgument(
        "openPostgresStore: max_asset_bytes and max_json_bytes must be below 1 GiB - 1 MiB "
        "(PostgreSQL's limit for one value)");
  if (options.schema.empty() || options.schema.size() > 63 || options.schema.find('\0') != std::string::npos)
    return invalidArgument("openPostgresStore: the schema name must have 1 to 63 bytes");
  {
    char* err = nullptr;
    PQconninfoOption* parsed = PQconninfoParse(conninfo.c_str(), &err);
    if (!parsed) {
      std::string msg = trimmed(err ? err : "out of memory");
      if (err) PQfreemem(err);
      return invalidArgument("PostgreSQL connection string " + describeConninfo(conninfo) + ": " + msg);
    }
    PQconninfoFree(parsed);
  }

  // The search_path names the schema as a quoted identifier (what PQescapeIdentifier makes, without
  // needing a connection): in double quotes, each double quote doubled.
  std::string quoted_schema = "\"";
  for (char ch : options.schema) {
    if (ch == '"') quoted_schema += '"';
    quoted_schema += ch;
  }
  quoted_schema += '"';
  FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<PgConn> first, PgConn::connect(conninfo, options, quoted_schema));
  {
    const std::string what = "checking the durability settings of PostgreSQL at " + describeConninfo(conninfo);
    FLEXI_ASSIGN_OR_RETURN(const std::string fsync, first->show("fsync", what));
    if (fsync != "on")
      return failedPrecondition(what + ": the server runs with fsync=" + fsync +
                                ", so a commit is not durable; the store refuses it (set fsync = on)");
  }
  FLEXI_RETURN_IF_ERROR(migrate(*first, options.schema, quoted_schema));
  auto store = std::make_unique<PostgresStore>(conninfo, options, std::move(quoted_schema), std::move(first));
  // A first statement through the pool: tables we cannot read are reported here, not on first use.
  const Status probe = store->assetRefs(std::string(1, '\0')).status();  // an id no session has, in practice
  if (!probe && probe.code() != StatusCode::kNotFound) return probe;
  return std::unique_ptr<SessionStore>(std::move(store));
}

}  // namespace flexi::server

// The module's one exported symbol (postgres_module.map): server/store/postgres_store_loader.cpp
// opens libflexi_store_postgres.so on the first --store postgresql://... and calls through this.
extern "C" __attribute__((visibility("default"))) const flexi::server::PostgresModuleV1* flexi_postgres_store_module() {
  static const flexi::server::PostgresModuleV1 module{flexi::server::kPostgresModuleAbi, &flexi::server::openPostgresStore,
                                                      &flexi::server::describeConninfo};
  return &module;
}
