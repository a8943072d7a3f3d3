#pragma once
// SessionStore: the durable state of the server behind one interface, so that the embedded SQLite
// store (server/store/sqlite_store.h) can later be replaced by a shared database for multi-node
// deployments. The store knows nothing of meshes, stickers or HTTP: it keeps bytes (assets) and
// JSON strings (session metadata, journal entries, snapshots) and never parses them.
//
// Model:
//  - Assets (meshes, images, ...) are content-addressed: the id of an asset is the lowercase hex
//    SHA-256 of its bytes, so the same bytes are stored once however many sessions use them.
//  - Asset references: a session records the assets it uses (addAssetRefs). Assets are shared, not
//    owned: deleteSession deletes an asset only when that session referenced it and no other
//    session references it any more (reference counting over the recorded references). An asset
//    that no session ever referenced (an upload whose session has not recorded it yet, or was
//    never created) is left in place by every deleteSession. Implementations may keep some assets
//    forever (SqliteStore: those stored before references existed, see sqlite_store.h).
//    Between putAsset and addAssetRefs an asset is unprotected: if the last session referencing
//    the same bytes is deleted in that window, the asset goes with it and addAssetRefs answers
//    kNotFound for it; the caller then puts the bytes again (putAsset is idempotent) and retries.
//    Recording the reference as soon as the session exists keeps that window short.
//  - A session is a metadata document plus an append-only journal of edits. Every entry has a
//    revision: 1 for the first edit, then +1 per edit, without gaps. append() is a compare-and-set
//    on the session's last revision (optimistic concurrency), so two writers that both saw
//    revision r cannot both become r + 1.
//  - A snapshot is the application's own serialized state at some revision, stored to make reloads
//    fast: replay the journal entries after the snapshot's revision on top of it.
//  - Compaction bounds the journal: once a snapshot at revision r is stored, compactJournal(r)
//    deletes the entries it covers (revision <= r). The journal is then the entries after some
//    revision c <= snapshot revision, still without gaps; revisions keep counting from
//    last_revision (an append after compaction is last_revision + 1, as before). Never can an
//    entry go that no snapshot covers, so the snapshot plus the stored entries always give the
//    state at last_revision. A crash between putSnapshot and compactJournal leaves the covered
//    entries in place (harmless: the next compaction takes them).
//
//  - Ownership (leases with fencing): a session is live on one node at a time. A node claims it
//    (claimLease) and gets a lease: owner (its node id), epoch and expiry. The expiry is on the
//    store's clock (PostgreSQL: now() of the database, so nodes' clocks do not matter; SQLite: the
//    process's clock, one machine). The epoch grows by one on every successful claim and never goes
//    back (a released or expired lease keeps its row and epoch), so it is a fencing token: every
//    journal append, snapshot and compaction names the lease it was made under (LeaseFence) and
//    the store checks it in the write's own transaction, refusing the write unless that lease is
//    still the session's current one and unexpired. A node that lost its lease (it paused past the
//    expiry, its database connection was cut, another node claimed the session) therefore cannot
//    write, whatever it believes. A claim succeeds when the session has no lease, when the lease
//    expired or was released, or when the claiming node holds it already (a restart under a stable
//    node id: the old process's writes are fenced off by the new epoch). The holder renews the
//    lease before it expires and stops serving the session before it can expire (the caller's
//    side: SessionManager). A write without a fence (LeaseFence{} : epoch 0, for single-writer
//    tools and tests) is refused while any node holds an unexpired lease on the session.
//    Refusals are kFailedPrecondition with a message starting with kLeaseRefusedPrefix
//    ("lease: session 'x' is owned by another node ('b', epoch 4) until 2026-12-24T00:01:02.345Z"),
//    so that callers can tell them from revision conflicts (isLeaseRefusal).
//
// Durability (the contract the application builds "acknowledged means durable" on): when a
// mutating method returns OK, its effect survives a crash of the process (kill -9) and of the
// machine (power loss), as far as the storage device honours fsync.
//
// Thread-safety: every method may be called from any thread, concurrently with any other method
// on the same store (the server calls it from its worker pool). Each method is atomic: a reader
// sees an append or a snapshot entirely or not at all. Implementations document their own
// throughput characteristics (e.g. writes serialized behind one lock).
// The store itself must outlive every call in flight: destroy it after the worker pool stopped.
//
// Errors: every method reports bad input and storage failures as a Status, never by throwing:
//  - kInvalidArgument: a malformed id (see the rules below), an empty media type;
//  - kNotFound: the named session or asset does not exist (an asset deleted with its last
//    session included);
//  - kFailedPrecondition: the session already exists (createSession), the expected revision is not
//    the current one (append; the message states the current revision), a snapshot past the end
//    of the journal or older than the stored one (putSnapshot), a compaction past the stored
//    snapshot or without one (compactJournal);
//  - kResourceExhausted: a configured size limit was exceeded;
//  - kStorageFull: the disk (or quota) is full; kUnavailable: the storage refuses writes for now
//    (a read-only file system, an unreachable or read-only database). Nothing was stored;
//  - kIoError / kParseError: the storage failed or is corrupt (the message says what was being
//    done and what the storage layer said).
//
// Ids: asset ids are exactly 64 lowercase hex digits (what putAsset returns). Session ids are
// chosen by the application (random 128-bit, hex); the store accepts any non-empty string of at
// most kMaxSessionIdBytes bytes.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace flexi::server {

/// Longest session id the store accepts, in bytes.
inline constexpr std::size_t kMaxSessionIdBytes = 256;

/// One stored asset.
struct Asset {
  std::string id;          ///< lowercase hex SHA-256 of `bytes` (64 characters)
  std::string media_type;  ///< as given to the first putAsset of these bytes, e.g. "model/gltf-binary"
  std::string bytes;       ///< the content (may be large: hundreds of MB)
};

/// One journal entry of a session.
struct JournalEntry {
  std::uint64_t revision = 0;  ///< 1, 2, 3, ... in order, without gaps
  std::string edit_json;       ///< the application's edit, as given to append()
  std::int64_t unix_ms = 0;    ///< when the entry was written (milliseconds since the Unix epoch, UTC)
};

/// The application's state at one revision (see putSnapshot).
struct SessionSnapshot {
  std::uint64_t revision = 0;  ///< the journal revision the state reflects (1..last_revision)
  std::string state_json;      ///< as given to putSnapshot()
  std::int64_t unix_ms = 0;    ///< when the snapshot was written (ms since the Unix epoch)
};

/// Everything stored for one session (loadSession).
struct SessionRecord {
  std::string id;
  std::string meta_json;              ///< as given to createSession()
  std::int64_t created_ms = 0;        ///< creation time (ms since the Unix epoch)
  std::int64_t last_activity_ms = 0;  ///< last create / append / snapshot / touch (ms since the epoch)
  std::uint64_t last_revision = 0;    ///< revision of the last journal entry; 0 when the journal is empty
  /// Every journal entry still stored, in revision order, without gaps, ending at last_revision:
  /// 1..last_revision when the journal was never compacted, else c + 1..last_revision after
  /// compactJournal(c) (c <= snapshot->revision). Entries a snapshot covers are returned too while
  /// they are stored; an application that restores from `snapshot` needs only the entries with
  /// revision > snapshot->revision.
  std::vector<JournalEntry> journal;
  /// The latest snapshot (highest revision), if any was stored.
  std::optional<SessionSnapshot> snapshot;
};

/// A node's lease on one session (claimLease, renewLease).
struct SessionLease {
  std::string owner;               ///< the node id that holds it
  std::uint64_t epoch = 0;         ///< the fencing token: 1 for the first claim, +1 on every claim after
  std::int64_t expires_ms = 0;     ///< when it expires on the store's clock (ms since the Unix epoch)
  std::int64_t store_now_ms = 0;   ///< the store's clock when the lease was written (same unit)
};

/// What a write names to be fenced: the lease it is made under. epoch 0: no lease (unfenced).
struct LeaseFence {
  std::string owner;        ///< node id
  std::uint64_t epoch = 0;  ///< SessionLease::epoch, 0 = unfenced
};

/// Every lease refusal's message starts with this (see "Ownership" above).
inline constexpr std::string_view kLeaseRefusedPrefix = "lease: ";
/// True for a lease refusal: kFailedPrecondition whose message starts with kLeaseRefusedPrefix
/// (the session is owned by another node, or this node's lease was lost or expired).
inline bool isLeaseRefusal(const Status& s) {
  return s.code() == StatusCode::kFailedPrecondition && s.message().starts_with(kLeaseRefusedPrefix);
}

/// Longest node id claimLease accepts, in bytes.
inline constexpr std::size_t kMaxNodeIdBytes = 255;

/// One line of listSessions().
struct SessionSummary {
  std::string id;
  std::int64_t created_ms = 0;        ///< ms since the Unix epoch
  std::uint64_t last_revision = 0;    ///< 0 when no edit was appended yet
  std::int64_t last_activity_ms = 0;  ///< ms since the Unix epoch (for idle eviction)
};

class SessionStore {
 public:
  virtual ~SessionStore() = default;

  // ---- Assets -------------------------------------------------------------------------------------

  /// Stores `bytes` under their SHA-256 and returns that id (64 lowercase hex digits). When the
  /// asset already exists this writes nothing and returns the same id (the first media type
  /// stays). `media_type` must be non-empty. Durable on return.
  virtual Expected<std::string> putAsset(std::string_view bytes, std::string_view media_type) = 0;
  /// The asset with this id; kNotFound when there is none (also when a concurrent deleteSession
  /// deletes it during the read), kInvalidArgument for a malformed id.
  virtual Expected<Asset> getAsset(const std::string& id) = 0;
  /// True when getAsset(id) would find the asset (false for a malformed id or a storage error).
  virtual bool hasAsset(const std::string& id) = 0;

  // ---- Sessions -----------------------------------------------------------------------------------

  /// Creates an empty session (no journal entry, last_revision 0). kFailedPrecondition when a
  /// session with this id exists. Durable on return.
  virtual Status createSession(const std::string& id, std::string_view meta_json) = 0;
  /// The session's metadata, journal and latest snapshot (see SessionRecord); kNotFound.
  virtual Expected<SessionRecord> loadSession(const std::string& id) = 0;
  /// Every session, oldest first (by creation time, then id). Journals are not read.
  virtual Expected<std::vector<SessionSummary>> listSessions() = 0;
  /// Deletes the session with its journal, snapshots and asset references, and every asset this
  /// session referenced that no other session references any more (see "Asset references" above;
  /// assets it never referenced stay). Atomic: the session and the assets it takes with it go
  /// together. kNotFound for an unknown session. Durable on return.
  virtual Status deleteSession(const std::string& id) = 0;
  /// Sets the session's last activity to now (e.g. when a client joins without editing); kNotFound.
  virtual Status touch(const std::string& id) = 0;
  /// Whether the store can take writes now: a small write that reaches the disk (and is then
  /// undone or harmless), without changing any session. OK, or why not: kStorageFull (no room),
  /// kUnavailable (read-only, unreachable), kIoError. For readiness checks (/readyz); cheap enough
  /// to call about once a second.
  virtual Status checkWritable() = 0;

  // ---- Asset references --------------------------------------------------------------------------

  /// Records that session `session_id` uses the assets `asset_ids`, so that they are kept while it
  /// exists (see deleteSession). Idempotent: an id already recorded, or repeated in the list, is
  /// recorded once. All or nothing: kInvalidArgument for a malformed session or asset id,
  /// kNotFound for an unknown session or an asset that is not stored (the message names it); then
  /// nothing is recorded. An empty list only checks the session. Durable on return.
  virtual Status addAssetRefs(const std::string& session_id, const std::vector<std::string>& asset_ids) = 0;
  /// The asset ids recorded for the session, sorted, each once; kNotFound for an unknown session.
  /// (For diagnostics and tests: the application keeps its own list in its metadata.)
  virtual Expected<std::vector<std::string>> assetRefs(const std::string& session_id) = 0;

  // ---- Journal and snapshots ----------------------------------------------------------------------

  /// Appends one edit as revision expected_revision + 1, only when the session's last revision is
  /// exactly `expected_revision`; returns the new revision. Otherwise nothing is written and the
  /// result is kFailedPrecondition with the current revision in the message ("... current revision
  /// is 7"). kNotFound for an unknown session. Returns only once the entry is durable: the
  /// application acknowledges an edit to its client only after this returned OK.
  /// With a `fence` (epoch > 0), only while that lease is the session's current one and unexpired;
  /// without (LeaseFence{}), only while no node holds an unexpired lease; else a lease refusal
  /// (isLeaseRefusal) and nothing is written. The check runs in the append's transaction.
  /// (Overrides repeat the default argument.)
  virtual Expected<std::uint64_t> append(const std::string& session_id, std::uint64_t expected_revision,
                                         std::string_view edit_json, const LeaseFence& fence = {}) = 0;
  /// Stores the application's state at `revision` (1..last_revision) as the session's snapshot,
  /// replacing older ones. Putting a snapshot at the stored snapshot's revision replaces it; at an
  /// older revision, or past the last revision, is kFailedPrecondition. Durable on return.
  /// Fenced as append() is.
  virtual Status putSnapshot(const std::string& session_id, std::uint64_t revision, std::string_view state_json,
                             const LeaseFence& fence = {}) = 0;
  /// Deletes the session's journal entries with revision <= `through_revision` and returns how many
  /// were deleted. The stored snapshot must cover them: `through_revision` <= its revision, else
  /// kFailedPrecondition and nothing is deleted (also when there is no snapshot; 0 is always
  /// allowed and deletes nothing). Idempotent: entries compacted before are not an error.
  /// last_revision and the snapshot stay; append() goes on from last_revision. kNotFound for an
  /// unknown session. Atomic and durable on return; a crash before it returns deletes all of
  /// them or none.
  /// Fenced as append() is.
  virtual Expected<std::uint64_t> compactJournal(const std::string& session_id, std::uint64_t through_revision,
                                                 const LeaseFence& fence = {}) = 0;

  // ---- Leases (see "Ownership" above) ------------------------------------------------------------

  /// Claims the session for `node_id` (1 to kMaxNodeIdBytes bytes) for `ttl` (> 0) from now on the
  /// store's clock: when it has no lease, its lease expired or was released, or `node_id` holds it
  /// already. Returns the new lease, whose epoch is higher than every earlier one of the session.
  /// Else a lease refusal naming the owner and the expiry ("lease: session 'x' is owned by another
  /// node ('b', epoch 4) until ..."). kNotFound for an unknown session, kInvalidArgument for an
  /// empty or too long node id or a ttl <= 0. Durable on return.
  virtual Expected<SessionLease> claimLease(const std::string& session_id, const std::string& node_id,
                                            std::chrono::milliseconds ttl) = 0;
  /// Extends the lease `fence` names to `ttl` from now, while it is still the session's current
  /// lease (also just after its expiry, while no other node claimed it: nothing was written under
  /// another lease meanwhile); else a lease refusal (lost: the message names the new owner).
  virtual Expected<SessionLease> renewLease(const std::string& session_id, const LeaseFence& fence,
                                            std::chrono::milliseconds ttl) = 0;
  /// Gives the lease up (it expires now; the epoch stays), so that another node may claim the
  /// session at once. OK also when the lease was lost or expired already (nothing to give up);
  /// kNotFound for an unknown session.
  virtual Status releaseLease(const std::string& session_id, const LeaseFence& fence) = 0;
  /// The session's lease as stored (possibly expired: compare expires_ms with store_now_ms), or
  /// nullopt when it was never claimed; kNotFound for an unknown session.
  virtual Expected<std::optional<SessionLease>> currentLease(const std::string& session_id) = 0;
};

}  // namespace flexi::server
