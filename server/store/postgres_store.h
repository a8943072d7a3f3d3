#pragma once
// The shared SessionStore: PostgreSQL (15, through plain libpq), for several server processes
// ("nodes") on one set of sessions. Same contract as the embedded SQLite store (session_store.h);
// `flexistickers serve --store postgresql://user@host:port/db` selects it.
//
// Where things are: everything is in the database, in one schema (options.schema, default
// "flexistickers"; created at open when missing):
//   schema_migrations(version, name, applied_at)  the schema versions applied, one row each
//   assets(id, media_type, size, bytes, created_ms)  the bytes as bytea, keyed by their SHA-256
//   sessions, journal(session_id, revision), snapshots, asset_refs  as in the SQLite store
// Strings the application hands over (session ids, media types, meta/edit/state JSON) are stored
// as bytea, byte for byte: the store never parses them, PostgreSQL's text type would refuse a NUL
// byte or invalid UTF-8 that the SQLite store keeps, and bytea orders ids bytewise (memcmp) like
// SQLite's BINARY collation, whatever the database's locale. (In psql: convert_from(id, 'UTF8').)
//
// Why assets are in the database and not on shared storage: every node must read every asset, and
// a bytea column is shared by construction; a shared file system (NFS, a bucket) would be a second
// stateful service to deploy, back up and keep consistent with the rows. In the database an asset's
// row and bytes commit in one transaction, so the SQLite store's machinery (file first, row second,
// an orphan sweep at open) is not needed, deleteSession removes an asset's bytes in the very
// transaction that removes its last reference, and a backup of the database (pg_dump, a base backup
// plus WAL) is a backup of everything. The reason the SQLite store keeps files -- one writer lock
// for the whole database, so an upload would stall every journal append -- does not hold here:
// PostgreSQL locks rows, and an upload only holds the lock of its own asset row. The price: an
// asset's bytes pass through the WAL once (written twice, like any row), a value is at most 1 GB
// (PostgreSQL's limit; max_asset_bytes below defaults to 512 MiB), and putAsset/getAsset hold the
// whole asset in memory (as the interface does anyway). The bytes column uses STORAGE EXTERNAL:
// out of line, not compressed (meshes, PNG and JPEG are compressed already; pglz would only burn
// CPU on them).
//
// Durability: every connection runs `SET synchronous_commit = on` (and the open checks that it
// took): COMMIT returns once the commit record is flushed to the server's WAL on disk (and, with
// synchronous standbys configured, once they confirmed it). So an OK from a mutating method means
// durable in the contract's sense. The open refuses a server running with fsync=off (its flushes
// are no-ops, and a power loss can lose or corrupt acknowledged commits).
//
// Atomicity and concurrency: every mutating method is one transaction (append is one statement).
// append() is a compare-and-set on sessions.last_revision: one UPDATE ... WHERE last_revision =
// expected that also inserts the journal row, so of two nodes that both saw revision r exactly one
// writes r + 1 (row locks order them; the loser re-checks the condition on the winner's row and
// matches nothing), with the primary key (session_id, revision) as a second guard. putSnapshot and
// compactJournal lock the session row, so the snapshot check and the deletion see the same state.
// deleteSession and addAssetRefs lock the asset rows they decide about (FOR UPDATE vs FOR KEY
// SHARE, in id order), so a reference recorded concurrently with the deletion of the last other
// session using the asset either lands first (the asset stays) or finds it gone (kNotFound, as the
// contract says). Reads: loadSession and assetRefs read in one REPEATABLE READ transaction (one
// consistent snapshot), the others are single statements. Writes to different sessions run in
// parallel up to the pool size; each commit costs one WAL flush on the server (group commit
// shares flushes between concurrent commits).
// Space: compacted journal rows and replaced snapshots become dead tuples that autovacuum (on by
// default) reclaims for reuse, so a session that snapshots and compacts stays at about its snapshot
// plus one period of journal, as on SQLite.
//
// Connections: a pool of at most options.pool_size libpq connections, opened on demand; a call
// waits for a free one. Statements are prepared once per connection. A connection that breaks (the
// server restarted, a network failure, pg_terminate_backend) is detected (PQstatus, and before
// reuse an idle connection is polled for an EOF or an error the server sent) and replaced by a new
// one on the next call; the call in flight when it broke fails with kIoError ("connection to
// PostgreSQL lost"), never a crash. For a write that failed that way the outcome is unknown: the
// server may have committed it before the connection broke (like the one edit in flight at a kill
// -9 of the SQLite store), so the message says so and the caller reloads before trusting its
// revision. Reads and the idempotent writes (putAsset, touch, addAssetRefs, putSnapshot) are
// retried once on a fresh connection; append, createSession, deleteSession and compactJournal are
// not (a committed first try would make the second misreport). Dead peers that send nothing are
// found by TCP keepalives and tcp_user_timeout (within about a minute). No advisory lock and no
// LISTEN is held across calls, so a reconnect loses no session state (the migration's advisory
// lock is transaction-scoped, see below). Statements are prepared per connection, so a pooler in
// front must keep server connections per client connection (PgBouncer: session pooling; HAProxy
// in TCP mode is fine).
//
// Schema migrations: kPostgresSchemaVersion is the version this build writes. The open runs, in one
// transaction holding pg_advisory_xact_lock(kPostgresAdvisoryLockClass, hashtext(schema)) so that
// nodes starting together migrate once and in order: create the schema and schema_migrations when
// missing, refuse a database whose schema is newer than this build knows (kFailedPrecondition: run
// a newer build) or a schema that has tables but no schema_migrations (someone else's), then apply
// every missing migration in version order, each recording its row. Migrations are append-only
// (never edit a shipped one) and additive, so that nodes of the previous version keep working on
// the migrated schema during a rolling upgrade.
//
// Errors (besides the contract's): SQLSTATE classes map to codes: 53100 disk full and 54000 program
// limit exceeded -> kResourceExhausted; XX001/XX002 data or index corrupted -> kParseError; unique
// violation of an append -> kFailedPrecondition; every other failure (connection refused or lost,
// statement_timeout 57014, too many connections, permissions) -> kIoError with what was being done,
// PostgreSQL's message and the SQLSTATE. Deadlocks (40P01) and serialization failures (40001) are
// retried up to 3 times before being reported.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "core/common/status.h"
#include "server/store/session_store.h"

namespace flexi::server {

/// The schema version this build writes (the highest row of schema_migrations).
/// 1: assets (bytea), sessions, journal, snapshots, asset_refs. 2: leases (session_store.h "Ownership").
inline constexpr int kPostgresSchemaVersion = 2;
/// The first key of the migration's advisory lock ("FLXS"); the second is hashtext(schema).
inline constexpr std::int32_t kPostgresAdvisoryLockClass = 0x464C5853;

struct PostgresStoreOptions {
  /// The schema (namespace) holding the store's tables; created at open when missing (needs the
  /// CREATE privilege on the database then). Several stores can share a database under different
  /// schemas (the tests do).
  std::string schema = "flexistickers";
  /// Connections kept open to the server (>= 1): how many calls run at once; more wait for a free
  /// connection. 8.
  int pool_size = 8;
  /// Seconds a connection attempt may take (libpq connect_timeout) before the call fails with
  /// kIoError. 5 s. A `connect_timeout` in the conninfo wins.
  int connect_timeout_s = 5;
  /// Server-side limit of one statement (SET statement_timeout), ms; 0 = none. A call whose
  /// statement runs longer (waiting on a lock included) fails with kIoError. 30 s: the largest
  /// asset over a slow link, with margin.
  int statement_timeout_ms = 30000;
  /// Largest asset putAsset accepts (bytes); larger ones are kResourceExhausted. 512 MiB
  /// (PostgreSQL refuses values over 1 GB).
  std::size_t max_asset_bytes = std::size_t{512} << 20;
  /// Largest meta_json / edit_json / state_json accepted (bytes); larger are kResourceExhausted. 64 MiB.
  std::size_t max_json_bytes = std::size_t{64} << 20;
  /// application_name of the connections (pg_stat_activity). A conninfo's own value wins.
  std::string application_name = "flexistickers";
};

/// True when `spec` names a PostgreSQL store: it starts with "postgresql://" or "postgres://".
bool isPostgresConninfo(const std::string& spec);

/// `conninfo` without its password, for logs ("postgresql://user@host:5432/db"); the input as
/// given when libpq cannot parse it (then it is refused at open anyway), with any password=... and
/// user:password@ removed.
std::string describeConninfo(const std::string& conninfo);

/// Connects to the database named by `conninfo` (a libpq connection URI or key=value string,
/// https://www.postgresql.org/docs/15/libpq-connect.html; a password is best kept in ~/.pgpass or
/// PGPASSFILE), checks the server's durability settings, creates or migrates the schema to
/// kPostgresSchemaVersion, and returns the store with one connection open.
/// Errors: kInvalidArgument (a conninfo libpq cannot parse, bad options), kIoError (the server
/// cannot be reached or refuses us, a statement failed), kFailedPrecondition (fsync=off on the
/// server, a newer schema version, a schema with foreign tables). Any number of stores (in one
/// process or many) may open one database and schema at once: that is the point.
Expected<std::unique_ptr<SessionStore>> openPostgresStore(const std::string& conninfo,
                                                          const PostgresStoreOptions& options = {});

}  // namespace flexi::server
