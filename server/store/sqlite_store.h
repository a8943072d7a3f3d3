#pragma once
// The embedded SessionStore: SQLite (Debian's libsqlite3) in a data directory, assets as files.
//
// Layout of `data_dir`:
//   flexistickers.db (+ -wal, -shm)  sessions, journals, snapshots, and one row per asset
//   assets/<sha256>                  the bytes of each asset, one immutable file per hash
//
// Why assets are files and not BLOBs: meshes and photographs reach hundreds of MB. As a BLOB, a
// 100 MB asset is written twice (WAL, then the checkpoint into the database), and for the whole
// write it holds SQLite's single writer lock, so every session's journal append -- the latency the
// user feels on each edit -- would wait behind an upload. As a file it is hashed and written with no
// lock held, read back without a transaction, and streamed or mmapped later if wanted. The price is
// keeping file and row consistent, which content addressing makes easy:
//   1. write assets/.tmp-<unique> , fsync it, rename it to assets/<sha256>, fsync the directory
//      (rename is atomic: a reader or a crash sees no file or the whole file; same bytes from two
//      racing writers rename onto the same name harmlessly);
//   2. only then insert the asset's row (one small transaction).
// A crash between 1 and 2 leaves an unreferenced but correct file that the next putAsset of those
// bytes adopts; a row never points at a file that was not durable first. Leftover .tmp- files
// from a crash are removed when the store opens.
//
// Durability settings (fixed, not options, because the server's contract depends on them):
//  - journal_mode=WAL: readers never block the writer and vice versa, and a commit is one
//    sequential append to the WAL.
//  - synchronous=FULL: the WAL is fsynced at every commit, so a transaction is on stable storage
//    when COMMIT returns. With NORMAL (SQLite's usual WAL pairing) the WAL is fsynced only at
//    checkpoints: a commit survives a crash of the process (the bytes are in the OS page cache) but
//    NOT a power loss or kernel crash, which can roll back the last acknowledged edits. "An edit is
//    acknowledged only after it is durable" therefore needs FULL. (A kill -9 test cannot tell the
//    two apart: only a power cut can, so this comment and the code review are the guard.)
//  - foreign_keys=ON: journal and snapshot rows die with their session (ON DELETE CASCADE).
//  - busy_timeout: another process on the same directory (a second server by mistake, the sqlite3
//    shell) makes us wait that long for its lock instead of failing at once.
//
// Schema versioning: PRAGMA user_version is the schema version (kSqliteSchemaVersion) and PRAGMA
// application_id marks the file as ours. Opening applies the missing migrations in one
// transaction; a database with a newer version (written by a newer build), a foreign application
// id, or tables but no version (some other SQLite database) is refused with a clear Status. A
// corrupt or non-SQLite file is an error Status too (SQLite says "file is not a database").
//
// Concurrency: all methods are thread-safe (see SessionStore). Writes go through one connection
// under a mutex -- SQLite allows one writer at a time anyway, and each commit costs one fsync, so
// writes are serialized at the disk's fsync rate (order of 1 ms on an SSD). Reads (loadSession,
// listSessions, getAsset's row lookup, hasAsset) use a small pool of read-only connections, so they
// proceed in parallel with each other and with the writer (WAL snapshot isolation: each read sees
// the last committed state as of its start). Every connection caches its prepared statements.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "core/common/status.h"
#include "server/store/session_store.h"

namespace flexi::server {

/// The schema version this build writes (PRAGMA user_version).
inline constexpr int kSqliteSchemaVersion = 1;
/// PRAGMA application_id of a FlexiStickers database ("FLXS").
inline constexpr std::int32_t kSqliteApplicationId = 0x464C5853;
/// The database's file name inside the data directory.
inline constexpr const char* kSqliteDatabaseFileName = "flexistickers.db";

struct SqliteStoreOptions {
  /// How long a statement waits for a lock held by another process (ms) before failing with "busy".
  int busy_timeout_ms = 5000;
  /// Largest asset putAsset accepts (bytes); larger ones are kResourceExhausted. 1 GiB.
  std::size_t max_asset_bytes = std::size_t{1} << 30;
  /// Largest meta_json / edit_json / state_json accepted (bytes); larger are kResourceExhausted. 64 MiB.
  std::size_t max_json_bytes = std::size_t{64} << 20;
  /// Read-only connections kept for parallel reads (>= 1). More readers wait for a free one.
  int reader_connections = 4;
  /// Re-hash every asset getAsset reads and fail with kParseError when the bytes do not match their
  /// id (costs about 2 ms per MB). Off: a size mismatch is still detected.
  bool verify_assets_on_read = false;
};

/// Opens (creating when missing) the store in `data_dir`: creates the directory, `data_dir/
/// flexistickers.db` and `data_dir/assets/`, and migrates the schema to kSqliteSchemaVersion.
/// Errors: kIoError (directory or file not creatable, SQLite I/O error), kParseError (not a SQLite
/// database, corrupt), kFailedPrecondition (newer schema version, another application's database),
/// kInvalidArgument (bad options). Several stores (or processes) may open one directory; SQLite's
/// locking keeps them consistent, but the server is meant to be its only user.
Expected<std::unique_ptr<SessionStore>> openSqliteStore(const std::string& data_dir,
                                                        const SqliteStoreOptions& options = {});

}  // namespace flexi::server
