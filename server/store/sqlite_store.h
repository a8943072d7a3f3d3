#pragma once
// The embedded SessionStore: SQLite (Debian's libsqlite3) in a data directory, assets as files.
//
// Layout of `data_dir`:
//   flexistickers.db (+ -wal, -shm)  sessions, journals, snapshots, one row per asset, and the
//                                    asset references (session, asset) of addAssetRefs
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
//   2. only then insert the asset's row (one small transaction), after checking -- under the
//      write lock, in that transaction -- that the file is still there (see "Deleting assets");
//      if it is not, write it again and retry.
// A row never points at a file that was not durable first. A crash between 1 and 2 leaves a
// correct file without a row, which the next open removes (below); leftover .tmp- files from a
// crash are removed then too. (A file without a row found by a running putAsset is adopted.)
//
// Deleting assets (deleteSession): one transaction deletes the session (its journal, snapshots and
// references go by ON DELETE CASCADE) and the rows of the assets it referenced that are now
// referenced by no session and not pinned; after the COMMIT the files of those rows are unlinked.
// Rows go before files so that a crash never leaves a row without its file: a crash between the
// commit and the unlink leaves files without a row, which the next open removes. Every unlink of
// an asset file -- here and at open -- happens while holding SQLite's write lock (BEGIN
// IMMEDIATE) and only after checking that the file has no row; every row insert checks that the
// file exists while holding the same lock. So a putAsset of the same bytes racing the deletion
// (in this process or another) either inserts its row first, and the file is kept, or finds its
// freshly written file unlinked and writes it again: it never ends with a row but no file. A
// putAsset that found the asset complete and returned before the deletion committed loses it
// (the deletion came after it); see SessionStore's "Asset references" for what the caller does.
// Files that fail to unlink (an I/O error) stay as orphans for the next open; deleteSession still
// succeeds, its rows are gone. The open's sweep lists assets/ and removes every file named like
// an asset id that has no row; it follows the same locking rule, so it is safe even while another
// process on the directory stores assets (its putAsset writes the file again). Other file names
// are left alone. The rule holds for every process that runs this code; a version-1 build that
// still has the directory open while a newer one migrates it does not check, so stop old servers
// before upgrading (the usual deployment: one server process per data directory).
//
// Pinned assets (schema version 2): the assets of a version-1 database were stored before
// sessions recorded references, so which old session uses which asset is unknown. The migration
// marks every asset that exists then as pinned, and pinned assets are never deleted: a legacy
// asset shared by an old session and a new one survives the deletion of the new one (and of the
// old one). Only assets first stored by this version can be collected.
//
// Snapshots and compaction: putSnapshot deletes the session's old snapshot row and inserts the new
// one in one transaction (rather than updating it in place, which writes the new record before
// freeing the old and so keeps room for two snapshots per session). compactJournal deletes the
// covered journal rows in one transaction, after checking under the write lock that the stored
// snapshot covers them. Deleted rows' pages go to SQLite's free list and are reused by the next
// appends and snapshots, so a session that snapshots and compacts periodically keeps the database
// at about its snapshot plus one period of journal, however many edits it took (the file never
// shrinks on its own: a journal that grew without compaction keeps its pages until VACUUM). A
// kill -9 at any point leaves either the old or the new snapshot and either all or none of the
// compacted rows (tests/server/store/sqlite_store_crash_test.cpp).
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
//  - foreign_keys=ON: journal, snapshot and reference rows die with their session (ON DELETE
//    CASCADE), and a reference cannot name a missing asset.
//  - busy_timeout: another process on the same directory (a second server by mistake, the sqlite3
//    shell) makes us wait that long for its lock instead of failing at once.
//
// Schema versioning: PRAGMA user_version is the schema version (kSqliteSchemaVersion) and PRAGMA
// application_id marks the file as ours. Opening applies the missing migrations in one
// transaction; a database with a newer version (written by a newer build), a foreign application
// id, or tables but no version (some other SQLite database) is refused with a clear Status. A
// corrupt or non-SQLite file is an error Status too (SQLite says "file is not a database").
//
// Leases (session_store.h "Ownership"): one row per claimed session in `leases`, on the process's
// clock (the store is for one machine: several processes on one data directory share that clock).
// A claim, a renewal and every fenced write check the row under the writer lock in their own
// transaction, so a write either sees the claim that fenced it off or committed before it. The
// usual deployment has one server per data directory, whose node id holds every lease; the same
// contract as the PostgreSQL store, so the server's code is the same on both.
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
/// 1: assets, sessions, journal, snapshots. 2: asset_refs, assets.pinned (see "Pinned assets").
/// 3: leases (session_store.h "Ownership").
inline constexpr int kSqliteSchemaVersion = 3;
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
/// flexistickers.db` and `data_dir/assets/`, migrates the schema to kSqliteSchemaVersion, and
/// removes the leftovers of crashed writers (dead .tmp- files, asset files without a row).
/// Errors: kIoError (directory or file not creatable, SQLite I/O error), kParseError (not a SQLite
/// database, corrupt), kFailedPrecondition (newer schema version, another application's database),
/// kInvalidArgument (bad options). Several stores (or processes) may open one directory; SQLite's
/// locking keeps them consistent, but the server is meant to be its only user.
Expected<std::unique_ptr<SessionStore>> openSqliteStore(const std::string& data_dir,
                                                        const SqliteStoreOptions& options = {});

}  // namespace flexi::server
