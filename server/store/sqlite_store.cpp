#include "server/store/sqlite_store.h"

#include <fcntl.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iterator>
#include <limits>
#include <mutex>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

#include "server/store/sha256.h"
#include "server/store/store_validation.h"

namespace flexi::server {
namespace {

namespace fs = std::filesystem;

constexpr const char* kAssetsDirName = "assets";
constexpr const char* kTempPrefix = ".tmp-";
// checkWritable() writes this much into the assets folder: a store that cannot hold it is not ready.
constexpr std::size_t kWritableProbeBytes = 64 * 1024;

std::int64_t nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// The argument rules both stores share (server/store/store_validation.h).
using store_rules::checkAssetId;
using store_rules::checkFence;
using store_rules::checkLeaseArgs;
using store_rules::fenceAdmits;
using store_rules::isLeaseOf;
using store_rules::leaseRefusal;
using store_rules::checkJsonSize;
using store_rules::checkPutAsset;
using store_rules::checkSessionId;
using store_rules::kMaxRevision;
using store_rules::quoteId;

// ---- Errors -----------------------------------------------------------------------------------------

// What a failed write says about the disk, from errno: the phrase the message ends with and the
// code (a full disk and a read-only one are the operator's to fix, and retried by the client).
struct DiskCondition {
  StatusCode code;
  const char* phrase;  // nullptr: nothing to add
};
DiskCondition diskCondition(int err, StatusCode otherwise) {
  if (err == ENOSPC || err == EDQUOT) return {StatusCode::kStorageFull, "the data directory's disk is full"};
  if (err == EROFS) return {StatusCode::kUnavailable, "the data directory is read-only"};
  return {otherwise, nullptr};
}

/// Creates `path`, writes `bytes` zeros, fsyncs and removes it: 0, or the errno of the first step
/// that failed. Tells what the disk says now when a write failed without a telling errno.
int writeProbe(const fs::path& path, std::size_t bytes) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return errno;
  const std::string zeros(bytes, '\0');
  std::size_t left = zeros.size();
  int err = 0;
  while (left > 0 && err == 0) {
    const ssize_t n = ::write(fd, zeros.data() + (zeros.size() - left), left);
    if (n < 0 && errno != EINTR) err = errno;
    if (n > 0) left -= static_cast<std::size_t>(n);
  }
  if (err == 0 && ::fsync(fd) != 0) err = errno;
  ::close(fd);
  ::unlink(path.c_str());
  return err;
}

DiskCondition conditionForSqlite(int rc, int system_errno) {
  switch (rc & 0xff) {
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return {StatusCode::kParseError, nullptr};
    case SQLITE_FULL:
      return {StatusCode::kStorageFull, "the data directory's disk is full"};
    case SQLITE_TOOBIG:
      return {StatusCode::kResourceExhausted, nullptr};
    case SQLITE_READONLY:
      return {StatusCode::kUnavailable, "the data directory is read-only"};
    default:  // SQLITE_IOERR_*, SQLITE_CANTOPEN, ...: what the system said decides
      return diskCondition(system_errno, StatusCode::kIoError);
  }
}

/// "<what>: <SQLite's message> (<name of the code>, code <n>)[: <the disk's condition>]".
Status sqliteError(sqlite3* db, int rc, std::string_view what) {
  std::string msg(what);
  msg += ": ";
  // sqlite3_errmsg describes the last failed call on `db`; without a handle only the code is known.
  msg += db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  msg += " (";
  msg += sqlite3_errstr(rc);
  msg += ", SQLite code " + std::to_string(rc) + ")";
  const int system_errno = db ? sqlite3_system_errno(db) : 0;
  DiskCondition c = conditionForSqlite(rc, system_errno);
  if (c.code == StatusCode::kIoError && db) {
    // SQLite reports the errno of its last system call, which later calls may have overwritten (a
    // file system the kernel took read-only after a disk error gives IOERR_WRITE with errno 0): a
    // probe next to the database says what the disk refuses now.
    const char* file = sqlite3_db_filename(db, "main");
    if (file != nullptr && *file != '\0') {
      const fs::path probe = fs::path(file).parent_path() /
                             (std::string(kTempPrefix) + std::to_string(::getpid()) + "-ioerror-probe");
      c = diskCondition(writeProbe(probe, 1), c.code);
    }
  }
  if (c.phrase)
    msg += std::string(": ") + c.phrase;
  else if (system_errno != 0 && (rc & 0xff) == SQLITE_IOERR)
    msg += std::string(": the system said ") + std::strerror(system_errno);
  return {c.code, std::move(msg)};
}

Status errnoError(std::string_view what, const fs::path& path, int err) {
  std::string msg = std::string(what) + " " + path.string() + ": " + std::strerror(err);
  const DiskCondition c = diskCondition(err, StatusCode::kIoError);
  if (c.phrase) msg += std::string(": ") + c.phrase;
  return {c.code, std::move(msg)};
}

// ---- Connections and statements ---------------------------------------------------------------------

/// A prepared statement borrowed from a connection's cache; reset and unbound when it goes away so
/// the next user starts clean (and no bound string_view outlives its call).
class Stmt {
 public:
  Stmt(sqlite3* db, sqlite3_stmt* stmt) : db_(db), stmt_(stmt) {}
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  Stmt(Stmt&& o) noexcept : db_(o.db_), stmt_(std::exchange(o.stmt_, nullptr)) {}
  ~Stmt() {
    if (stmt_) {
      sqlite3_reset(stmt_);
      sqlite3_clear_bindings(stmt_);
    }
  }

  Stmt& bind(int index, std::int64_t value) {
    if (rc_ == SQLITE_OK) rc_ = sqlite3_bind_int64(stmt_, index, value);
    return *this;
  }
  /// Binds text without copying: the bytes must live until the statement is done (this call).
  Stmt& bind(int index, std::string_view text) {
    // A null pointer would bind SQL NULL; an empty string_view may carry one.
    if (rc_ == SQLITE_OK)
      rc_ = sqlite3_bind_text64(stmt_, index, text.data() ? text.data() : "", text.size(), SQLITE_STATIC, SQLITE_UTF8);
    return *this;
  }

  /// Runs one step: true when a row is ready, false when the statement is done.
  Expected<bool> step(std::string_view what) {
    if (rc_ != SQLITE_OK) return sqliteError(db_, rc_, what);
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    return sqliteError(db_, rc, what);
  }
  /// Runs a statement that returns no row.
  Status run(std::string_view what) {
    Expected<bool> r = step(what);
    if (!r) return r.status();
    return Status::ok();
  }

  std::int64_t int64(int column) const { return sqlite3_column_int64(stmt_, column); }
  std::string text(int column) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, column));
    const int n = sqlite3_column_bytes(stmt_, column);
    return p ? std::string(p, static_cast<std::size_t>(n)) : std::string();
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_;
  int rc_ = SQLITE_OK;  // first bind error, reported by step()
};

/// One SQLite connection and its prepared-statement cache. Used by one thread at a time (the store's
/// locks guarantee it), hence SQLITE_OPEN_NOMUTEX.
class Connection {
 public:
  static Expected<std::unique_ptr<Connection>> open(const std::string& path, bool read_only, int busy_timeout_ms) {
    sqlite3* db = nullptr;
    const int flags = (read_only ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
                      SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE;
    const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
    std::unique_ptr<Connection> conn(new Connection(db));  // closes `db` on every path below
    if (rc != SQLITE_OK) return sqliteError(db, rc, "opening SQLite database " + path);
    sqlite3_extended_result_codes(db, 1);
    const int brc = sqlite3_busy_timeout(db, busy_timeout_ms);
    if (brc != SQLITE_OK) return sqliteError(db, brc, "setting busy_timeout on " + path);
    return conn;
  }

  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  ~Connection() {
    for (auto& [sql, stmt] : cache_) sqlite3_finalize(stmt);
    if (db_) sqlite3_close_v2(db_);
  }

  sqlite3* handle() const { return db_; }

  /// The cached prepared statement for `sql` (prepared on first use).
  Expected<Stmt> prepare(const char* sql, std::string_view what) {
    auto it = cache_.find(sql);
    if (it == cache_.end()) {
      sqlite3_stmt* stmt = nullptr;
      const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr);
      if (rc != SQLITE_OK) {
        sqlite3_finalize(stmt);
        return sqliteError(db_, rc, what);
      }
      it = cache_.emplace(sql, stmt).first;
    }
    return Stmt(db_, it->second);
  }

  /// Runs SQL text (possibly several statements) without caching: schema, pragmas, BEGIN/COMMIT.
  Status exec(const char* sql, std::string_view what) {
    const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, nullptr);
    if (rc != SQLITE_OK) return sqliteError(db_, rc, what);
    return Status::ok();
  }

  /// The first column of the first row of `sql` as an integer (PRAGMA user_version, COUNT(*), ...).
  Expected<std::int64_t> queryInt(const char* sql, std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(Stmt stmt, prepare(sql, what));
    FLEXI_ASSIGN_OR_RETURN(bool row, stmt.step(what));
    if (!row) return ioError(std::string(what) + ": no result");
    return stmt.int64(0);
  }
  Expected<std::string> queryText(const char* sql, std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(Stmt stmt, prepare(sql, what));
    FLEXI_ASSIGN_OR_RETURN(bool row, stmt.step(what));
    if (!row) return ioError(std::string(what) + ": no result");
    return stmt.text(0);
  }

 private:
  explicit Connection(sqlite3* db) : db_(db) {}
  sqlite3* db_;
  std::unordered_map<std::string, sqlite3_stmt*> cache_;
};

/// A transaction that rolls back unless committed. `immediate` takes the write lock at BEGIN, so a
/// writer never fails half-way on a lock upgrade (another process holding it makes BEGIN wait up to
/// busy_timeout instead).
class Transaction {
 public:
  explicit Transaction(Connection& conn) : conn_(conn) {}
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction() {
    // After a failed COMMIT SQLite may already have rolled back (then autocommit is on again).
    if (active_ && !sqlite3_get_autocommit(conn_.handle())) (void)conn_.exec("ROLLBACK", "rolling back");
  }
  Status begin(bool immediate, std::string_view what) {
    FLEXI_RETURN_IF_ERROR(conn_.exec(immediate ? "BEGIN IMMEDIATE" : "BEGIN", what));
    active_ = true;
    return Status::ok();
  }
  Status commit(std::string_view what) {
    FLEXI_RETURN_IF_ERROR(conn_.exec("COMMIT", what));
    active_ = false;
    return Status::ok();
  }

 private:
  Connection& conn_;
  bool active_ = false;
};

// ---- Files ------------------------------------------------------------------------------------------

Status fsyncPath(const fs::path& path, int open_flags) {
  const int fd = ::open(path.c_str(), open_flags | O_CLOEXEC);
  if (fd < 0) return errnoError("opening", path, errno);
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) return errnoError("fsync of", path, err);
  return Status::ok();
}
Status fsyncDirectory(const fs::path& dir) { return fsyncPath(dir, O_RDONLY | O_DIRECTORY); }

/// Size of a regular file, or nullopt when there is none at `path`.
std::optional<std::uint64_t> regularFileSize(const fs::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return std::nullopt;
  return static_cast<std::uint64_t>(st.st_size);
}

std::atomic<std::uint64_t> g_temp_counter{0};

/// Writes `bytes` to dir/name so that a reader or a crash sees either no file or the whole durable
/// file: temp file, fsync, rename over the final name, fsync of the directory (the rename itself).
Status writeFileAtomically(const fs::path& dir, const std::string& name, std::string_view bytes) {
  // The temp name carries our pid so that the cleanup at open can tell a dead writer's leftovers
  // from a live writer's work in progress.
  const fs::path tmp = dir / (std::string(kTempPrefix) + std::to_string(::getpid()) + "-" +
                              std::to_string(g_temp_counter.fetch_add(1)) + "-" + name);
  const fs::path final_path = dir / name;
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return errnoError("creating", tmp, errno);
  auto fail = [&](std::string_view what, int err) {
    ::close(fd);
    ::unlink(tmp.c_str());
    return errnoError(what, tmp, err);
  };
  const char* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return fail("writing", errno);
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) return fail("fsync of", errno);
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    return errnoError("closing", tmp, err);
  }
  if (::rename(tmp.c_str(), final_path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    return errnoError("renaming into place", final_path, err);
  }
  return fsyncDirectory(dir);
}

Expected<std::string> readWholeFile(const fs::path& path, std::uint64_t expected_size) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return errnoError("opening asset file", path, errno);
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return errnoError("stat of asset file", path, err);
  }
  if (static_cast<std::uint64_t>(st.st_size) != expected_size) {
    ::close(fd);
    return parseError("asset file " + path.string() + " has " + std::to_string(st.st_size) + " bytes, the store " +
                      "recorded " + std::to_string(expected_size) + " (damaged outside the store)");
  }
  std::string bytes(static_cast<std::size_t>(expected_size), '\0');
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::read(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = n < 0 ? errno : EIO;
      ::close(fd);
      return errnoError("reading asset file", path, err);
    }
    done += static_cast<std::size_t>(n);
  }
  ::close(fd);
  return bytes;
}

/// Removes temp files left by writers that died (their pid no longer exists).
void removeDeadTempFiles(const fs::path& dir) {
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(kTempPrefix, 0) != 0) continue;
    const std::size_t start = std::strlen(kTempPrefix);
    const std::size_t dash = name.find('-', start);
    if (dash == std::string::npos) continue;
    const long pid = std::strtol(name.substr(start, dash - start).c_str(), nullptr, 10);
    if (pid <= 0 || pid == ::getpid()) continue;
    if (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) fs::remove(it->path(), ec);
  }
}

// ---- Schema -----------------------------------------------------------------------------------------

// kMigrations[v] takes the schema from version v to v + 1. Append, never edit a shipped one.
constexpr const char* kMigrations[] = {
    // 0 -> 1
    R"sql(
CREATE TABLE assets(
  id TEXT PRIMARY KEY NOT NULL,       -- lowercase hex SHA-256 of the bytes (the file assets/<id>)
  media_type TEXT NOT NULL,
  size INTEGER NOT NULL,              -- bytes
  created_ms INTEGER NOT NULL
) STRICT, WITHOUT ROWID;
CREATE TABLE sessions(
  id TEXT PRIMARY KEY NOT NULL,
  meta_json TEXT NOT NULL,
  created_ms INTEGER NOT NULL,
  last_activity_ms INTEGER NOT NULL,
  last_revision INTEGER NOT NULL DEFAULT 0   -- revision of the last journal row, 0 when none
) STRICT;
CREATE TABLE journal(
  session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  revision INTEGER NOT NULL,          -- 1, 2, ... per session without gaps
  edit_json TEXT NOT NULL,
  unix_ms INTEGER NOT NULL,
  PRIMARY KEY(session_id, revision)
) STRICT;
CREATE TABLE snapshots(               -- the latest snapshot of each session
  session_id TEXT PRIMARY KEY NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  revision INTEGER NOT NULL,
  state_json TEXT NOT NULL,
  unix_ms INTEGER NOT NULL
) STRICT;
)sql",
    // 1 -> 2: asset references. Every asset stored so far is pinned: no version-1 session
    // recorded which assets it uses, so none of them may ever be collected (see the header).
    R"sql(
ALTER TABLE assets ADD COLUMN pinned INTEGER NOT NULL DEFAULT 0;  -- 1: never deleted
UPDATE assets SET pinned = 1;
CREATE TABLE asset_refs(              -- session_id uses asset_id (addAssetRefs)
  session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  asset_id TEXT NOT NULL REFERENCES assets(id),
  PRIMARY KEY(session_id, asset_id)
) STRICT, WITHOUT ROWID;
-- "does any session still use this asset" at deletion, and SQLite's foreign key check when an
-- asset row is deleted.
CREATE INDEX asset_refs_by_asset ON asset_refs(asset_id);
)sql",
    // 2 -> 3: leases (session_store.h "Ownership"). The row stays after a release or expiry so that
    // epochs only grow.
    R"sql(
CREATE TABLE leases(
  session_id TEXT PRIMARY KEY NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  owner TEXT NOT NULL,                -- node id
  epoch INTEGER NOT NULL,             -- 1, 2, ...: +1 per claim (the fencing token)
  expires_ms INTEGER NOT NULL         -- ms since the Unix epoch, the process's clock
) STRICT, WITHOUT ROWID;
)sql",
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kSqliteSchemaVersion),
              "one migration per schema version");

Status migrate(Connection& db, const std::string& path) {
  const std::string what = "migrating the schema of " + path;
  Transaction txn(db);
  FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
  // Read again under the write lock: another process may have migrated meanwhile.
  FLEXI_ASSIGN_OR_RETURN(const std::int64_t version, db.queryInt("PRAGMA user_version", what));
  if (version == kSqliteSchemaVersion) return Status::ok();  // rolls back the empty transaction
  for (std::int64_t v = version; v < kSqliteSchemaVersion; ++v)
    FLEXI_RETURN_IF_ERROR(db.exec(kMigrations[v], what + " to version " + std::to_string(v + 1)));
  const std::string pragmas = "PRAGMA user_version = " + std::to_string(kSqliteSchemaVersion) +
                              "; PRAGMA application_id = " + std::to_string(kSqliteApplicationId) + ";";
  FLEXI_RETURN_IF_ERROR(db.exec(pragmas.c_str(), what));
  return txn.commit(what);
}

/// Reads the header of an existing or new file and refuses what this build must not touch.
Status checkSchema(Connection& db, const std::string& path) {
  // The first read of the file: a non-SQLite or corrupt file fails here ("file is not a database").
  FLEXI_ASSIGN_OR_RETURN(const std::int64_t app_id,
                         db.queryInt("PRAGMA application_id", "reading the header of " + path));
  FLEXI_ASSIGN_OR_RETURN(const std::int64_t version,
                         db.queryInt("PRAGMA user_version", "reading the schema version of " + path));
  if (app_id != 0 && app_id != kSqliteApplicationId)
    return failedPrecondition(path + " is the SQLite database of another application (application_id " +
                              std::to_string(app_id) + "), not a FlexiStickers store");
  if (version > kSqliteSchemaVersion)
    return failedPrecondition(path + " has schema version " + std::to_string(version) +
                              ", newer than this build supports (" + std::to_string(kSqliteSchemaVersion) +
                              "); run a newer FlexiStickers or use another data directory");
  if (version < 0) return failedPrecondition(path + " has an invalid schema version " + std::to_string(version));
  if (version == 0) {
    FLEXI_ASSIGN_OR_RETURN(const std::int64_t tables,
                           db.queryInt("SELECT COUNT(*) FROM sqlite_schema", "reading the schema of " + path));
    if (tables > 0)
      return failedPrecondition(path +
                                " is an SQLite database with tables but no FlexiStickers schema version; "
                                "refusing to modify it");
  }
  return Status::ok();
}

/// WAL, synchronous=FULL, foreign keys: see the header for why each one.
Status configureWriter(Connection& db, const std::string& path) {
  FLEXI_ASSIGN_OR_RETURN(const std::string mode, db.queryText("PRAGMA journal_mode = WAL", "enabling WAL on " + path));
  if (mode != "wal") return ioError("enabling WAL on " + path + ": SQLite kept journal mode '" + mode + "'");
  FLEXI_RETURN_IF_ERROR(db.exec("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON", "configuring " + path));
  // Both pragmas are silently ignored in some builds or states; durability depends on them.
  FLEXI_ASSIGN_OR_RETURN(const std::int64_t sync, db.queryInt("PRAGMA synchronous", "configuring " + path));
  FLEXI_ASSIGN_OR_RETURN(const std::int64_t fk, db.queryInt("PRAGMA foreign_keys", "configuring " + path));
  if (sync != 2 || fk != 1)
    return ioError("configuring " + path + ": SQLite refused synchronous=FULL or foreign_keys=ON");
  return Status::ok();
}

/// Unlinks assets_dir/<id> for each id that has no row, holding SQLite's write lock from the row
/// check to the unlink: a putAsset inserts a row only under that lock and after seeing its file, so
/// no row appears between our check and our unlink, and a putAsset whose file we unlinked sees it
/// gone and writes it again (see the header's "Deleting assets"). The caller holds write_mu_ (or
/// is the open, before the store exists). A file that fails to unlink stays for the next open.
Status unlinkFilesWithoutRow(Connection& db, const fs::path& assets_dir, const std::vector<std::string>& ids,
                             std::string_view what) {
  if (ids.empty()) return Status::ok();
  Transaction txn(db);
  FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
  for (const std::string& id : ids) {
    FLEXI_ASSIGN_OR_RETURN(Stmt s, db.prepare("SELECT 1 FROM assets WHERE id = ?1", what));
    s.bind(1, std::string_view(id));
    FLEXI_ASSIGN_OR_RETURN(const bool has_row, s.step(what));
    if (!has_row) ::unlink((assets_dir / id).c_str());  // ENOENT: already gone, fine
  }
  // Nothing was written: the commit only releases the lock (no WAL write, no fsync).
  return txn.commit(what);
}

/// The open's sweep: removes asset files that have no row (a crash after a deleteSession's commit
/// and before its unlink, or between a putAsset's rename and its row).
Status removeOrphanAssetFiles(Connection& db, const fs::path& assets_dir) {
  std::vector<std::string> candidates;
  std::error_code ec;
  for (fs::directory_iterator it(assets_dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::string name = it->path().filename().string();
    if (isSha256Hex(name)) candidates.push_back(std::move(name));
  }
  if (ec) return ioError("listing " + assets_dir.string() + ": " + ec.message());
  return unlinkFilesWithoutRow(db, assets_dir, candidates,
                               "removing asset files without a row in " + assets_dir.string());
}

// ---- The store --------------------------------------------------------------------------------------

class SqliteStore final : public SessionStore {
 public:
  SqliteStore(std::string db_path, fs::path assets_dir, const SqliteStoreOptions& options,
              std::unique_ptr<Connection> writer)
      : db_path_(std::move(db_path)),
        assets_dir_(std::move(assets_dir)),
        options_(options),
        writer_(std::move(writer)) {}

  ~SqliteStore() override {
    // Readers first: the last connection to close checkpoints the WAL into the database.
    free_readers_.clear();
    writer_.reset();
  }

  Expected<std::string> putAsset(std::string_view bytes, std::string_view media_type) override {
    FLEXI_RETURN_IF_ERROR(checkPutAsset(bytes, media_type, options_.max_asset_bytes));
    // Hashing and the file write hold no lock: concurrent uploads and journal appends go on.
    std::string id = sha256Hex(bytes);
    const std::string what = "storing asset " + id;
    const fs::path path = assets_dir_ / id;
    FLEXI_ASSIGN_OR_RETURN(const std::optional<AssetRow> row, findAsset(id, what));
    if (row && regularFileSize(path) == row->size) return id;  // stored already: nothing to write
    // Each round: make the file complete, then insert the row if the file is still there. A
    // concurrent deleteSession collecting these bytes may unlink the file between the two (it
    // unlinks only files without a row); then write it again. Each retry needs another deletion of
    // these very bytes in that window, so a few rounds are plenty.
    constexpr int kMaxRounds = 8;
    for (int round = 0; round < kMaxRounds; ++round) {
      // A file of the right size is a complete earlier write (it was renamed in only after fsync)
      // whose row a crash prevented, or a racing putAsset's; adopt it. Otherwise (missing,
      // damaged) write it.
      if (regularFileSize(path) != bytes.size()) FLEXI_RETURN_IF_ERROR(writeFileAtomically(assets_dir_, id, bytes));
      FLEXI_ASSIGN_OR_RETURN(const bool stored, insertRowIfFileIsThere(id, media_type, bytes.size(), what));
      if (stored) return id;
    }
    return ioError(what + ": its file was deleted " + std::to_string(kMaxRounds) +
                   " times while being stored (by concurrent deletions of sessions using these bytes)");
  }

  Expected<Asset> getAsset(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkAssetId(id));
    const std::string what = "reading asset " + id;
    FLEXI_ASSIGN_OR_RETURN(const std::optional<AssetRow> row, findAsset(id, what));
    if (!row) return notFound("no asset " + id);
    Asset asset;
    asset.id = id;
    asset.media_type = row->media_type;
    Expected<std::string> bytes = readWholeFile(assets_dir_ / id, row->size);
    if (!bytes) {
      // A deleteSession may have collected the asset between the row lookup and the read: that is
      // "not found", while a file missing under a row is damage (the I/O error says which file).
      if (!regularFileSize(assets_dir_ / id)) {
        FLEXI_ASSIGN_OR_RETURN(const std::optional<AssetRow> again, findAsset(id, what));
        if (!again) return notFound("no asset " + id + " (deleted with the last session that used it)");
      }
      return bytes.status();
    }
    asset.bytes = std::move(bytes).value();
    if (options_.verify_assets_on_read && sha256Hex(asset.bytes) != id)
      return parseError("asset file " + (assets_dir_ / id).string() + " does not hash to its id (damaged)");
    return asset;
  }

  bool hasAsset(const std::string& id) override {
    if (!isSha256Hex(id)) return false;
    Expected<std::optional<AssetRow>> row = findAsset(id, "looking up asset " + id);
    return row && row->has_value() && regularFileSize(assets_dir_ / id) == (*row)->size;
  }

  Status createSession(const std::string& id, std::string_view meta_json) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    FLEXI_RETURN_IF_ERROR(checkJsonSize(meta_json, options_.max_json_bytes, "meta_json"));
    const std::string what = "creating session " + quoteId(id);
    std::lock_guard lock(write_mu_);
    FLEXI_ASSIGN_OR_RETURN(Stmt insert,
                           writer_->prepare("INSERT INTO sessions(id, meta_json, created_ms, last_activity_ms) "
                                            "VALUES(?1, ?2, ?3, ?3) ON CONFLICT(id) DO NOTHING",
                                            what));
    FLEXI_RETURN_IF_ERROR(insert.bind(1, std::string_view(id)).bind(2, meta_json).bind(3, nowMs()).run(what));
    if (sqlite3_changes(writer_->handle()) == 0)
      return failedPrecondition("session " + quoteId(id) + " already exists");
    return Status::ok();
  }

  Expected<SessionRecord> loadSession(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    const std::string what = "loading session " + quoteId(id);
    FLEXI_ASSIGN_OR_RETURN(ReaderLease reader, acquireReader(what));
    Connection& db = reader.conn();
    // One read transaction: session row, journal and snapshot from the same committed state.
    Transaction txn(db);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/false, what));
    SessionRecord rec;
    {
      FLEXI_ASSIGN_OR_RETURN(
          Stmt s,
          db.prepare("SELECT meta_json, created_ms, last_activity_ms, last_revision FROM sessions WHERE id = ?1",
                     what));
      s.bind(1, std::string_view(id));
      FLEXI_ASSIGN_OR_RETURN(const bool found, s.step(what));
      if (!found) return notFound("no session " + quoteId(id));
      rec.id = id;
      rec.meta_json = s.text(0);
      rec.created_ms = s.int64(1);
      rec.last_activity_ms = s.int64(2);
      rec.last_revision = static_cast<std::uint64_t>(s.int64(3));
    }
    {
      FLEXI_ASSIGN_OR_RETURN(
          Stmt s,
          db.prepare("SELECT revision, edit_json, unix_ms FROM journal WHERE session_id = ?1 ORDER BY revision", what));
      s.bind(1, std::string_view(id));
      // Compaction may have left far fewer entries than last_revision: no reserve by revision.
      while (true) {
        FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
        if (!row) break;
        rec.journal.push_back({static_cast<std::uint64_t>(s.int64(0)), s.text(1), s.int64(2)});
      }
    }
    {
      FLEXI_ASSIGN_OR_RETURN(
          Stmt s, db.prepare("SELECT revision, state_json, unix_ms FROM snapshots WHERE session_id = ?1", what));
      s.bind(1, std::string_view(id));
      FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
      if (row) rec.snapshot = SessionSnapshot{static_cast<std::uint64_t>(s.int64(0)), s.text(1), s.int64(2)};
    }
    FLEXI_RETURN_IF_ERROR(txn.commit(what));
    return rec;
  }

  Expected<std::vector<SessionSummary>> listSessions() override {
    const std::string what = "listing sessions";
    FLEXI_ASSIGN_OR_RETURN(ReaderLease reader, acquireReader(what));
    FLEXI_ASSIGN_OR_RETURN(
        Stmt s,
        reader.conn().prepare(
            "SELECT id, created_ms, last_revision, last_activity_ms FROM sessions ORDER BY created_ms, id", what));
    std::vector<SessionSummary> out;
    while (true) {
      FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
      if (!row) break;
      out.push_back({s.text(0), s.int64(1), static_cast<std::uint64_t>(s.int64(2)), s.int64(3)});
    }
    return out;
  }

  Status deleteSession(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    const std::string what = "deleting session " + quoteId(id);
    std::lock_guard lock(write_mu_);
    std::vector<std::string> collected;  // asset rows deleted, whose files go after the commit
    {
      Transaction txn(*writer_);
      FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
      std::vector<std::string> referenced;
      {
        FLEXI_ASSIGN_OR_RETURN(Stmt s, writer_->prepare("SELECT asset_id FROM asset_refs WHERE session_id = ?1", what));
        s.bind(1, std::string_view(id));
        while (true) {
          FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
          if (!row) break;
          referenced.push_back(s.text(0));
        }
      }
      {
        // The journal, snapshot and reference rows go with it (ON DELETE CASCADE).
        FLEXI_ASSIGN_OR_RETURN(Stmt del, writer_->prepare("DELETE FROM sessions WHERE id = ?1", what));
        FLEXI_RETURN_IF_ERROR(del.bind(1, std::string_view(id)).run(what));
        if (sqlite3_changes(writer_->handle()) == 0) return notFound("no session " + quoteId(id));
      }
      for (const std::string& asset_id : referenced) {
        // This session's references are gone now; any left belong to other sessions.
        FLEXI_ASSIGN_OR_RETURN(Stmt del, writer_->prepare("DELETE FROM assets WHERE id = ?1 AND pinned = 0 AND NOT "
                                                          "EXISTS(SELECT 1 FROM asset_refs WHERE asset_id = ?1)",
                                                          what));
        FLEXI_RETURN_IF_ERROR(del.bind(1, std::string_view(asset_id)).run(what));
        if (sqlite3_changes(writer_->handle()) != 0) collected.push_back(asset_id);
      }
      FLEXI_RETURN_IF_ERROR(txn.commit(what));
    }
    // The deletion is durable; the files are cleanup. Should it fail (SQLite busy, I/O error), the
    // files have no row, so the next open removes them: the session is deleted either way.
    (void)unlinkFilesWithoutRow(*writer_, assets_dir_, collected, "removing the asset files of " + what);
    return Status::ok();
  }

  Status addAssetRefs(const std::string& session_id, const std::vector<std::string>& asset_ids) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    for (const std::string& asset_id : asset_ids) FLEXI_RETURN_IF_ERROR(checkAssetId(asset_id));
    const std::string what = "recording the assets of session " + quoteId(session_id);
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
    FLEXI_RETURN_IF_ERROR(lastRevision(session_id, what).status());  // kNotFound for an unknown session
    for (const std::string& asset_id : asset_ids) {
      // Checked here rather than left to the foreign key, for a kNotFound that names the asset.
      {
        FLEXI_ASSIGN_OR_RETURN(Stmt s, writer_->prepare("SELECT 1 FROM assets WHERE id = ?1", what));
        s.bind(1, std::string_view(asset_id));
        FLEXI_ASSIGN_OR_RETURN(const bool found, s.step(what));
        if (!found) return notFound("no asset " + asset_id + " (never stored, or deleted with its last session)");
      }
      FLEXI_ASSIGN_OR_RETURN(Stmt ins, writer_->prepare("INSERT INTO asset_refs(session_id, asset_id) VALUES(?1, ?2) "
                                                        "ON CONFLICT DO NOTHING",
                                                        what));
      FLEXI_RETURN_IF_ERROR(ins.bind(1, std::string_view(session_id)).bind(2, std::string_view(asset_id)).run(what));
    }
    return txn.commit(what);
  }

  Expected<std::vector<std::string>> assetRefs(const std::string& session_id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    const std::string what = "listing the assets of session " + quoteId(session_id);
    FLEXI_ASSIGN_OR_RETURN(ReaderLease reader, acquireReader(what));
    Connection& db = reader.conn();
    Transaction txn(db);  // the session check and the list from the same committed state
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/false, what));
    {
      FLEXI_ASSIGN_OR_RETURN(Stmt s, db.prepare("SELECT 1 FROM sessions WHERE id = ?1", what));
      s.bind(1, std::string_view(session_id));
      FLEXI_ASSIGN_OR_RETURN(const bool found, s.step(what));
      if (!found) return notFound("no session " + quoteId(session_id));
    }
    std::vector<std::string> out;
    {
      FLEXI_ASSIGN_OR_RETURN(
          Stmt s, db.prepare("SELECT asset_id FROM asset_refs WHERE session_id = ?1 ORDER BY asset_id", what));
      s.bind(1, std::string_view(session_id));
      while (true) {
        FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
        if (!row) break;
        out.push_back(s.text(0));
      }
    }
    FLEXI_RETURN_IF_ERROR(txn.commit(what));
    return out;
  }

  Status touch(const std::string& id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(id));
    const std::string what = "touching session " + quoteId(id);
    std::lock_guard lock(write_mu_);
    FLEXI_ASSIGN_OR_RETURN(Stmt upd, writer_->prepare("UPDATE sessions SET last_activity_ms = ?2 WHERE id = ?1", what));
    FLEXI_RETURN_IF_ERROR(upd.bind(1, std::string_view(id)).bind(2, nowMs()).run(what));
    if (sqlite3_changes(writer_->handle()) == 0) return notFound("no session " + quoteId(id));
    return Status::ok();
  }

  Status checkWritable() override {
    // The asset files: room for a small file, written and synced as an asset is, then removed (a
    // crash in between leaves a temp file, which open() cleans up).
    const fs::path probe = assets_dir_ / (std::string(kTempPrefix) + std::to_string(::getpid()) + "-writable-probe");
    if (const int err = writeProbe(probe, kWritableProbeBytes); err != 0)
      return errnoError("checking that the store can write: writing", probe, err);
    // The database: a committed write of the header (the schema version, set to what it is).
    const std::string what = "checking that the store can write to its database";
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
    const std::string pragma = "PRAGMA user_version = " + std::to_string(kSqliteSchemaVersion);
    FLEXI_RETURN_IF_ERROR(writer_->exec(pragma.c_str(), what));
    return txn.commit(what);
  }

  Expected<std::uint64_t> append(const std::string& session_id, std::uint64_t expected_revision,
                                 std::string_view edit_json, const LeaseFence& fence = {}) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkJsonSize(edit_json, options_.max_json_bytes, "edit_json"));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    if (expected_revision >= kMaxRevision) return invalidArgument("expected revision out of range");
    const std::string what = "appending to session " + quoteId(session_id);
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
    FLEXI_ASSIGN_OR_RETURN(const std::uint64_t current, lastRevision(session_id, what));
    FLEXI_RETURN_IF_ERROR(checkLease(session_id, fence, what));
    if (current != expected_revision)
      return failedPrecondition("session " + quoteId(session_id) + ": expected revision " +
                                std::to_string(expected_revision) + " but the current revision is " +
                                std::to_string(current));
    const auto revision = static_cast<std::int64_t>(expected_revision + 1);
    const std::int64_t now = nowMs();
    {
      FLEXI_ASSIGN_OR_RETURN(
          Stmt ins, writer_->prepare(
                        "INSERT INTO journal(session_id, revision, edit_json, unix_ms) VALUES(?1, ?2, ?3, ?4)", what));
      FLEXI_RETURN_IF_ERROR(
          ins.bind(1, std::string_view(session_id)).bind(2, revision).bind(3, edit_json).bind(4, now).run(what));
    }
    {
      FLEXI_ASSIGN_OR_RETURN(
          Stmt upd,
          writer_->prepare("UPDATE sessions SET last_revision = ?2, last_activity_ms = ?3 WHERE id = ?1", what));
      FLEXI_RETURN_IF_ERROR(upd.bind(1, std::string_view(session_id)).bind(2, revision).bind(3, now).run(what));
    }
    // synchronous=FULL: COMMIT returns after the WAL is fsynced, so the entry is durable here.
    FLEXI_RETURN_IF_ERROR(txn.commit(what));
    return static_cast<std::uint64_t>(revision);
  }

  Status putSnapshot(const std::string& session_id, std::uint64_t revision, std::string_view state_json,
                     const LeaseFence& fence = {}) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkJsonSize(state_json, options_.max_json_bytes, "state_json"));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    const std::string what = "storing a snapshot of session " + quoteId(session_id);
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
    FLEXI_ASSIGN_OR_RETURN(const std::uint64_t current, lastRevision(session_id, what));
    FLEXI_RETURN_IF_ERROR(checkLease(session_id, fence, what));
    if (revision == 0 || revision > current)
      return failedPrecondition("snapshot of session " + quoteId(session_id) + " at revision " +
                                std::to_string(revision) + ": the journal holds revisions 1.." +
                                std::to_string(current));
    {
      FLEXI_ASSIGN_OR_RETURN(Stmt s, writer_->prepare("SELECT revision FROM snapshots WHERE session_id = ?1", what));
      s.bind(1, std::string_view(session_id));
      FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
      if (row && static_cast<std::uint64_t>(s.int64(0)) > revision)
        return failedPrecondition("snapshot of session " + quoteId(session_id) + " at revision " +
                                  std::to_string(revision) + " is older than the stored one (revision " +
                                  std::to_string(s.int64(0)) + ")");
    }
    const std::int64_t now = nowMs();
    {
      // Delete, then insert (in this one transaction): the old snapshot's pages go to the free list
      // first and the new one reuses them. An in-place update writes the new record before it frees
      // the old one, so every database would grow to hold two snapshots of each session.
      FLEXI_ASSIGN_OR_RETURN(Stmt del, writer_->prepare("DELETE FROM snapshots WHERE session_id = ?1", what));
      FLEXI_RETURN_IF_ERROR(del.bind(1, std::string_view(session_id)).run(what));
    }
    {
      FLEXI_ASSIGN_OR_RETURN(Stmt up,
                             writer_->prepare("INSERT INTO snapshots(session_id, revision, state_json, unix_ms) "
                                              "VALUES(?1, ?2, ?3, ?4)",
                                              what));
      FLEXI_RETURN_IF_ERROR(up.bind(1, std::string_view(session_id))
                                .bind(2, static_cast<std::int64_t>(revision))
                                .bind(3, state_json)
                                .bind(4, now)
                                .run(what));
    }
    {
      FLEXI_ASSIGN_OR_RETURN(Stmt upd,
                             writer_->prepare("UPDATE sessions SET last_activity_ms = ?2 WHERE id = ?1", what));
      FLEXI_RETURN_IF_ERROR(upd.bind(1, std::string_view(session_id)).bind(2, now).run(what));
    }
    return txn.commit(what);
  }

  Expected<std::uint64_t> compactJournal(const std::string& session_id, std::uint64_t through_revision,
                                         const LeaseFence& fence = {}) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    if (through_revision >= kMaxRevision) return invalidArgument("compaction revision out of range");
    const std::string what = "compacting the journal of session " + quoteId(session_id);
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
    FLEXI_RETURN_IF_ERROR(lastRevision(session_id, what).status());  // kNotFound for an unknown session
    FLEXI_RETURN_IF_ERROR(checkLease(session_id, fence, what));
    if (through_revision == 0) return std::uint64_t{0};              // rolls back the empty transaction
    {
      // Checked under the write lock, in this transaction: no entry goes that the stored snapshot
      // does not cover, whatever runs concurrently.
      FLEXI_ASSIGN_OR_RETURN(Stmt s, writer_->prepare("SELECT revision FROM snapshots WHERE session_id = ?1", what));
      s.bind(1, std::string_view(session_id));
      FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
      if (!row)
        return failedPrecondition("journal of session " + quoteId(session_id) + " compacted through revision " +
                                  std::to_string(through_revision) + ": there is no snapshot to cover it");
      if (static_cast<std::uint64_t>(s.int64(0)) < through_revision)
        return failedPrecondition("journal of session " + quoteId(session_id) + " compacted through revision " +
                                  std::to_string(through_revision) + ": the snapshot covers only revisions up to " +
                                  std::to_string(s.int64(0)));
    }
    {
      FLEXI_ASSIGN_OR_RETURN(Stmt del,
                             writer_->prepare("DELETE FROM journal WHERE session_id = ?1 AND revision <= ?2", what));
      FLEXI_RETURN_IF_ERROR(
          del.bind(1, std::string_view(session_id)).bind(2, static_cast<std::int64_t>(through_revision)).run(what));
    }
    const auto deleted = static_cast<std::uint64_t>(sqlite3_changes(writer_->handle()));
    // synchronous=FULL: durable once COMMIT returns, like every other write.
    FLEXI_RETURN_IF_ERROR(txn.commit(what));
    return deleted;
  }

  Expected<SessionLease> claimLease(const std::string& session_id, const std::string& node_id,
                                    std::chrono::milliseconds ttl) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkLeaseArgs(node_id, ttl));
    const std::string what = "claiming the lease of session " + quoteId(session_id);
    return leaseWrite(session_id, what, [&](const std::optional<SessionLease>& current,
                                            std::int64_t now) -> Expected<SessionLease> {
      if (current && current->expires_ms > now && current->owner != node_id)
        return leaseRefusal(session_id, LeaseFence{}, current, now);
      SessionLease lease{node_id, current ? current->epoch + 1 : 1, now + ttl.count(), now};
      FLEXI_RETURN_IF_ERROR(writeLease(session_id, lease, what));
      return lease;
    });
  }

  Expected<SessionLease> renewLease(const std::string& session_id, const LeaseFence& fence,
                                    std::chrono::milliseconds ttl) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkLeaseArgs(fence.owner, ttl));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    const std::string what = "renewing the lease of session " + quoteId(session_id);
    return leaseWrite(session_id, what, [&](const std::optional<SessionLease>& current,
                                            std::int64_t now) -> Expected<SessionLease> {
      // Also just after the expiry: the epoch is unchanged, so nobody wrote under another lease.
      if (!isLeaseOf(current, fence)) return leaseRefusal(session_id, fence, current, now);
      SessionLease lease{fence.owner, fence.epoch, now + ttl.count(), now};
      FLEXI_RETURN_IF_ERROR(writeLease(session_id, lease, what));
      return lease;
    });
  }

  Status releaseLease(const std::string& session_id, const LeaseFence& fence) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    FLEXI_RETURN_IF_ERROR(checkFence(fence));
    const std::string what = "releasing the lease of session " + quoteId(session_id);
    return leaseWrite(session_id, what, [&](const std::optional<SessionLease>& current, std::int64_t now) {
      if (!isLeaseOf(current, fence) || current->expires_ms <= now)
        return Status::ok();  // lost or expired already: nothing to give up
      return writeLease(session_id, SessionLease{fence.owner, fence.epoch, now, now}, what);
    });
  }

  Expected<std::optional<SessionLease>> currentLease(const std::string& session_id) override {
    FLEXI_RETURN_IF_ERROR(checkSessionId(session_id));
    const std::string what = "reading the lease of session " + quoteId(session_id);
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/false, what));
    FLEXI_RETURN_IF_ERROR(lastRevision(session_id, what).status());  // kNotFound
    return leaseRow(session_id, nowMs(), what);
  }

 private:
  /// A lease write: under the write lock, in an immediate transaction on an existing session
  /// (else kNotFound), `body(current lease row or nullopt, the store's clock in ms)` returns a
  /// Status or an Expected; the transaction commits when it is OK and rolls back otherwise.
  template <class Body>
  auto leaseWrite(const std::string& session_id, const std::string& what, Body&& body)
      -> decltype(body(std::optional<SessionLease>{}, std::int64_t{})) {
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
    FLEXI_RETURN_IF_ERROR(lastRevision(session_id, what).status());  // kNotFound
    const std::int64_t now = nowMs();
    FLEXI_ASSIGN_OR_RETURN(const std::optional<SessionLease> current, leaseRow(session_id, now, what));
    auto result = body(current, now);
    if (!result) return result;
    FLEXI_RETURN_IF_ERROR(txn.commit(what));
    return result;
  }

  struct AssetRow {
    std::string media_type;
    std::uint64_t size = 0;
  };

  /// A read-only connection borrowed from the pool, returned when the lease goes away.
  class ReaderLease {
   public:
    ReaderLease(SqliteStore* store, std::unique_ptr<Connection> conn) : store_(store), conn_(std::move(conn)) {}
    ReaderLease(ReaderLease&& o) noexcept : store_(o.store_), conn_(std::move(o.conn_)) {}
    ReaderLease(const ReaderLease&) = delete;
    ReaderLease& operator=(const ReaderLease&) = delete;
    ~ReaderLease() {
      if (conn_) store_->releaseReader(std::move(conn_));
    }
    Connection& conn() { return *conn_; }

   private:
    SqliteStore* store_;
    std::unique_ptr<Connection> conn_;
  };

  Expected<ReaderLease> acquireReader(std::string_view what) {
    std::unique_lock lock(pool_mu_);
    pool_cv_.wait(lock, [&] { return !free_readers_.empty() || open_readers_ < options_.reader_connections; });
    if (!free_readers_.empty()) {
      std::unique_ptr<Connection> conn = std::move(free_readers_.back());
      free_readers_.pop_back();
      return ReaderLease(this, std::move(conn));
    }
    ++open_readers_;  // reserve the slot, open without holding the pool lock
    lock.unlock();
    Expected<std::unique_ptr<Connection>> conn = openReader();
    if (!conn) {
      lock.lock();
      --open_readers_;
      pool_cv_.notify_one();
      return Status(conn.status().code(), std::string(what) + ": " + conn.status().message());
    }
    return ReaderLease(this, std::move(conn).value());
  }

  Expected<std::unique_ptr<Connection>> openReader() {
    FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<Connection> conn,
                           Connection::open(db_path_, /*read_only=*/true, options_.busy_timeout_ms));
    FLEXI_RETURN_IF_ERROR(conn->exec("PRAGMA query_only = ON", "configuring a reader of " + db_path_));
    return conn;
  }

  void releaseReader(std::unique_ptr<Connection> conn) {
    {
      std::lock_guard lock(pool_mu_);
      free_readers_.push_back(std::move(conn));
    }
    pool_cv_.notify_one();
  }

  Expected<std::optional<AssetRow>> findAsset(const std::string& id, std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(ReaderLease reader, acquireReader(what));
    FLEXI_ASSIGN_OR_RETURN(Stmt s, reader.conn().prepare("SELECT media_type, size FROM assets WHERE id = ?1", what));
    s.bind(1, std::string_view(id));
    FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
    if (!row) return std::optional<AssetRow>();
    return std::optional<AssetRow>(AssetRow{s.text(0), static_cast<std::uint64_t>(s.int64(1))});
  }

  /// Inserts the asset's row (when missing) if its file is in place with `size` bytes; false, with
  /// nothing written, when the file is gone. The check and the insert happen under write_mu_ and
  /// SQLite's write lock, which every unlink of an asset file also holds (unlinkFilesWithoutRow), so
  /// the file cannot vanish between them: a row is never inserted without its file.
  Expected<bool> insertRowIfFileIsThere(const std::string& id, std::string_view media_type, std::uint64_t size,
                                        std::string_view what) {
    std::lock_guard lock(write_mu_);
    Transaction txn(*writer_);
    FLEXI_RETURN_IF_ERROR(txn.begin(/*immediate=*/true, what));
    if (regularFileSize(assets_dir_ / id) != size) return false;  // rolls back the empty transaction
    FLEXI_ASSIGN_OR_RETURN(
        Stmt insert, writer_->prepare("INSERT INTO assets(id, media_type, size, created_ms) VALUES(?1, ?2, ?3, ?4) "
                                      "ON CONFLICT(id) DO NOTHING",
                                      what));
    FLEXI_RETURN_IF_ERROR(insert.bind(1, std::string_view(id))
                              .bind(2, media_type)
                              .bind(3, static_cast<std::int64_t>(size))
                              .bind(4, nowMs())
                              .run(what));
    FLEXI_RETURN_IF_ERROR(txn.commit(what));
    return true;
  }

  /// The session's lease row, on the writer inside its transaction; nullopt when never claimed.
  Expected<std::optional<SessionLease>> leaseRow(const std::string& session_id, std::int64_t now,
                                                 std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(Stmt s,
                           writer_->prepare("SELECT owner, epoch, expires_ms FROM leases WHERE session_id = ?1", what));
    s.bind(1, std::string_view(session_id));
    FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
    if (!row) return std::optional<SessionLease>();
    return std::optional<SessionLease>(
        SessionLease{s.text(0), static_cast<std::uint64_t>(s.int64(1)), s.int64(2), now});
  }

  Status writeLease(const std::string& session_id, const SessionLease& lease, std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(Stmt s, writer_->prepare("INSERT INTO leases(session_id, owner, epoch, expires_ms) "
                                                    "VALUES(?1, ?2, ?3, ?4) ON CONFLICT(session_id) DO UPDATE SET "
                                                    "owner = excluded.owner, epoch = excluded.epoch, "
                                                    "expires_ms = excluded.expires_ms",
                                                    what));
    return s.bind(1, std::string_view(session_id))
        .bind(2, std::string_view(lease.owner))
        .bind(3, static_cast<std::int64_t>(lease.epoch))
        .bind(4, lease.expires_ms)
        .run(what);
  }

  /// The fence check of a write, on the writer inside its transaction (session_store.h "Ownership").
  Status checkLease(const std::string& session_id, const LeaseFence& fence, std::string_view what) {
    const std::int64_t now = nowMs();
    FLEXI_ASSIGN_OR_RETURN(const std::optional<SessionLease> current, leaseRow(session_id, now, what));
    if (fenceAdmits(fence, current, now)) return Status::ok();
    return leaseRefusal(session_id, fence, current, now);
  }

  /// The session's last revision, on the writer inside its transaction; kNotFound.
  Expected<std::uint64_t> lastRevision(const std::string& session_id, std::string_view what) {
    FLEXI_ASSIGN_OR_RETURN(Stmt s, writer_->prepare("SELECT last_revision FROM sessions WHERE id = ?1", what));
    s.bind(1, std::string_view(session_id));
    FLEXI_ASSIGN_OR_RETURN(const bool row, s.step(what));
    if (!row) return notFound("no session " + quoteId(session_id));
    return static_cast<std::uint64_t>(s.int64(0));
  }

  const std::string db_path_;
  const fs::path assets_dir_;
  const SqliteStoreOptions options_;

  std::mutex write_mu_;  // one writer at a time on writer_ (SQLite has one write lock anyway)
  std::unique_ptr<Connection> writer_;

  std::mutex pool_mu_;
  std::condition_variable pool_cv_;
  std::vector<std::unique_ptr<Connection>> free_readers_;
  int open_readers_ = 0;  // leased + free
};

}  // namespace

Expected<std::unique_ptr<SessionStore>> openSqliteStore(const std::string& data_dir,
                                                        const SqliteStoreOptions& options) {
  if (data_dir.empty()) return invalidArgument("openSqliteStore: empty data directory");
  if (options.busy_timeout_ms < 0) return invalidArgument("openSqliteStore: busy_timeout_ms < 0");
  if (options.reader_connections < 1) return invalidArgument("openSqliteStore: reader_connections < 1");
  if (options.max_asset_bytes == 0 || options.max_json_bytes == 0)
    return invalidArgument("openSqliteStore: max_asset_bytes and max_json_bytes must be > 0");

  const fs::path dir(data_dir);
  const fs::path assets_dir = dir / kAssetsDirName;
  std::error_code ec;
  fs::create_directories(assets_dir, ec);
  if (ec) return ioError("creating the store directory " + assets_dir.string() + ": " + ec.message());
  const std::string db_path = (dir / kSqliteDatabaseFileName).string();
  if (fs::exists(db_path, ec) && !fs::is_regular_file(db_path, ec))
    return ioError("the store database " + db_path + " exists but is not a regular file");

  FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<Connection> writer,
                         Connection::open(db_path, /*read_only=*/false, options.busy_timeout_ms));
  FLEXI_RETURN_IF_ERROR(checkSchema(*writer, db_path));
  FLEXI_RETURN_IF_ERROR(configureWriter(*writer, db_path));
  FLEXI_RETURN_IF_ERROR(migrate(*writer, db_path));
  // Make the directory entries themselves durable (new database file, new assets folder).
  FLEXI_RETURN_IF_ERROR(fsyncDirectory(dir));
  FLEXI_RETURN_IF_ERROR(fsyncDirectory(assets_dir));
  removeDeadTempFiles(assets_dir);
  FLEXI_RETURN_IF_ERROR(removeOrphanAssetFiles(*writer, assets_dir));

  auto store = std::make_unique<SqliteStore>(db_path, assets_dir, options, std::move(writer));
  // Open one reader now so that an unusable file is reported here rather than on the first read.
  FLEXI_ASSIGN_OR_RETURN(const auto sessions, store->listSessions());
  (void)sessions;
  return std::unique_ptr<SessionStore>(std::move(store));
}

}  // namespace flexi::server
