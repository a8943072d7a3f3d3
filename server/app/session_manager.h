#pragma once
// The live sessions of a server: created from an uploaded mesh, kept in memory while used,
// journaled in the store (server/store/session_store.h) edit by edit, reloaded from the newest
// snapshot plus the journal entries after it, after a restart or once idle ones were unloaded.
//
// Edits. An edit is validated against the current state (session_state.h), appended to the store
// as revision r + 1, and only then applied and acknowledged: an acknowledged edit survives kill -9.
// Undo and redo are edits too ({"op": "undo"}): replaying the journal gives the same states. The
// live edit and the replay go through the same two calls (EditHistory::prepare, then commit), so
// they cannot disagree.
//
// Snapshots (bounded journals). Every snapshot_every_revisions revisions (or snapshot_tail_bytes
// of journal), and when a session leaves memory or the manager stops, the session's history
// (toSnapshotJson, session_state_json.h: undo/redo states, cursor, merge key, remembered request ids) is
// stored as its snapshot and the journal entries it covers are deleted (compactJournal). The
// history is copied under the session's lock after the edit's append committed and its ack went
// out; serializing and writing happen on the manager's snapshot thread, off the edit's path. A
// crash at any point loses nothing acknowledged: the entries go only after the snapshot that
// covers them is durable, and a reload replays whatever the snapshot does not cover.
//
// Frames. Painting runs on the manager's own render threads, never in the edit's call: an edit
// marks its session dirty and returns; a render thread paints the newest state and hands the
// frame to the session's subscribers (WebSocket connections). Edits arriving during a paint are
// coalesced into the next one, so a client dragging faster than the painter never builds a
// backlog; the frame carries the revision it shows. During a drag (image-side moves) frames are
// half resolution; once edits settle a full-resolution frame follows. Fairness: the render threads
// take the dirty session due longest; a session edited during its paint is queued again when that
// paint ends (behind those that waited meanwhile) and is never taken by a second thread.
//
// Ownership (several nodes on one shared store; session_store.h "Ownership"). A session is live on
// one node at a time: the manager claims the session's lease when it creates or loads it (a session
// another node holds is not loaded: get() answers the store's lease refusal, isLeaseRefusal),
// renews every live session's lease every lease_ttl / 3 on its lease thread, and journals,
// snapshots and compacts under that lease (the store refuses a write under a lost one). A session
// whose renewal was refused (another node claimed it), or that could not be renewed before its
// local deadline (lease_ttl * 4/5 after the last successful claim or renewal began: the lease has
// not expired on the store's clock yet), leaves memory without writing anything more, and its
// subscribers get on_moved (WebSocket close kCloseSessionMoved: the client reconnects through the
// balancer, which routes it to the node that now holds it). Sessions leaving memory (idle,
// evicted, the manager stopping) release their leases after their last snapshot.
//
// Thread-safety: every member may be called from any thread.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "core/io/mesh_reader.h"
#include "protocol/edit.h"
#include "server/app/session_state.h"
#include "server/app/session_state_json.h"
#include "core/texturing/texturing_engine.h"
#include "server/store/session_store.h"

namespace flexi::server {

struct ManagerOptions {
  TexturingOptions texturing;             // atlas size, renderer, paint options
  SessionLimits limits;                   // stickers, constraints per sticker
  size_t max_live_sessions = 64;          // in memory at once; the least recently used idle one is unloaded
  std::chrono::seconds idle_unload{600};  // a session nobody watches or edits for this long leaves memory
  int64_t max_mesh_faces = 2'000'000;
  size_t max_sessions = 10000;            // sessions in the store; creating one more is refused (503)
  // Painters shared by all sessions; 0: one per hardware thread the process may run on
  // (defaultRenderThreads()). Each paint also spreads over every core (TBB), but a frame's serial
  // parts (mapping sync, encode) would leave cores idle with fewer painters than cores.
  int render_threads = 0;
  int render_nice = 5;                    // nice increment of the painters (Linux, per thread; 0 = none)
  std::chrono::milliseconds settle{150};  // after the last drag edit, a full-resolution frame
  // ... or after 1.5 times the interval between the drag's last two edits, when that is longer, up
  // to this: a client dragging at 5 edits/s (200 ms apart) otherwise "settled" between every two
  // edits and got a full frame (3.5x a preview's CPU) for each.
  std::chrono::milliseconds max_settle{1000};
  int frame_png_compression = 1;          // zlib level of full frames (speed over size)
  bool frame_png_fast = true;             // and ImageWriteOptions::png_fast (Sub filter, Z_RLE)
  int preview_jpeg_quality = 85;          // JPEG quality of preview frames
  // Retention: a session idle (no edit, nobody watching) for longer than this is deleted like
  // DELETE /v1/sessions/{id} does, by a sweep every session_ttl / 10 (at most every minute).
  // 0 keeps sessions forever.
  std::chrono::seconds session_ttl{0};
  // Snapshots and journal compaction (see the top of this file). A snapshot is written once this
  // many revisions were journaled since the last one; 0: never by count.
  uint64_t snapshot_every_revisions = 1000;
  // ... or once the journal entries since the last snapshot hold this many bytes (edit JSON); 0:
  // never by size. 1 MiB: about 7,000 drag steps.
  size_t snapshot_tail_bytes = size_t{1} << 20;
  // ... or once they hold this fraction of the last snapshot's size, and at least
  // snapshot_min_tail_bytes: the journal left beside a snapshot then never outgrows it, so the
  // store stays within about twice what the snapshot alone takes, and each snapshot written is paid
  // for by at least half its size in edits. 0: off.
  double snapshot_tail_fraction = 0.5;
  size_t snapshot_min_tail_bytes = size_t{64} << 10;  // 64 KiB: about 450 drag steps
  // Also when a session leaves memory (idle, or evicted for max_live_sessions) and when the manager
  // stops, if anything was journaled since its last snapshot: its next load replays nothing.
  bool snapshot_on_unload = true;
  // This node's id in the store's leases (session_store.h "Ownership"): stable across restarts
  // where the deployment gives stable names (a StatefulSet pod), so that a restarted node takes its
  // sessions back at once; unique among the nodes sharing a store. "local": one server per data
  // directory (the SQLite store).
  std::string node_id = "local";
  // How long a lease lasts on the store's clock; renewed every lease_ttl / 3. After a node dies,
  // its sessions can be claimed by another node once this expired.
  std::chrono::milliseconds lease_ttl{10000};
  // Behind a balancer that hashes on the session id, the node that created a session (POST
  // /v1/sessions goes to any node) or that held it before the nodes changed is often not the one
  // its requests are routed to: that node would answer "owned by another node" until the holder
  // let go. So, with handoff_idle > 0, a session's lease is released right after its creation, and
  // the lease thread releases (after a snapshot) the lease of every session nobody watched or used
  // here for handoff_idle. The session stays in memory, dormant: if its next request comes here,
  // the lease is claimed again and, when nobody else held it meanwhile (the epoch went up by one
  // only), the session goes on from memory; otherwise the node the balancer picks claims it and
  // loads it from the store. 0: never (one node, the SQLite store).
  std::chrono::milliseconds handoff_idle{0};
};

/// What a subscriber receives: one painted frame, encoded once for every subscriber. Immutable once
/// made; the session keeps its latest one for clients that join later (LiveSession::latestFrame).
struct FrameEvent {
  uint64_t revision = 0;
  int width = 0, height = 0;
  bool preview = false;  // half resolution, during a drag
  int64_t painted_texels = 0;
  double seconds = 0;                   // sync + paint wall time
  std::vector<StickerStatus> stickers;  // painted or why not
  // PNG (RGBA, coverage in alpha) for full frames, JPEG (RGB: the composite a viewer shows; 10x
  // faster to encode) for previews during drags.
  std::string encoded;
  bool jpeg = false;
};
struct Subscriber {
  std::function<void(const FrameEvent&)> on_frame;
  std::function<void(const nlohmann::json&)> on_event;  // state changes, errors of the painter
  std::function<void(const std::string& reason)> on_removed;  // the session was deleted
  // The session left this node without being deleted (its lease was lost): reconnect, the balancer
  // routes to the node that holds it now.
  std::function<void(const std::string& reason)> on_moved;
};

/// A frame painted on request (LiveSession::renderNow) and the revision whose state it shows.
struct RenderedAtlas {
  uint64_t revision = 0;
  AtlasFrame frame;
};

class LiveSession;

class SessionManager {
 public:
  SessionManager(std::shared_ptr<SessionStore> store, ManagerOptions options);
  ~SessionManager();  // stops the render threads

  /// Creates a session from mesh bytes (format by content, else `format_hint`: a file name or
  /// extension). Stores the mesh as an asset. Errors: bad mesh (kParseError / kInvalidArgument),
  /// too many faces, store failure.
  Expected<std::shared_ptr<LiveSession>> create(std::string_view mesh_bytes, const std::string& format_hint);
  /// The same without waiting for the setup (atlas, factorization, painters: seconds for a large
  /// mesh): the mesh is read and checked now, the rest runs on a builder thread whose progress
  /// buildStatus() reports. Returns the new session's id.
  Expected<std::string> createAsync(std::string mesh_bytes, const std::string& format_hint);
  struct BuildStatus {
    std::string stage;  // "reading", "atlas", "geodesics", "painter", "ready"
    double fraction = 0;
    bool done = false;
    Status error;  // when done: why the build failed (then the session does not exist)
  };
  /// The build of a session createAsync started (kept until the server stops), or nullopt.
  std::optional<BuildStatus> buildStatus(const std::string& id) const;
  /// Watches a build that is still running: `fn` is called with its current status at once, then
  /// on the builder thread at every change, the last time with done set. Callbacks run without
  /// the manager's locks held; one may still arrive just after unwatchBuild. nullopt (and no call)
  /// when no build of `id` is running.
  std::optional<uint64_t> watchBuild(const std::string& id, std::function<void(const BuildStatus&)> fn);
  void unwatchBuild(const std::string& id, uint64_t token);

  /// The live session, loaded from the store when not in memory. kNotFound for an unknown id.
  Expected<std::shared_ptr<LiveSession>> get(const std::string& id);
  /// Stores an image for sessions to use (decoded once to check it); returns its asset id and size.
  struct StoredImage {
    std::string id;
    int width = 0, height = 0;
  };
  /// With `session_id`, the image is recorded as used by that session (SessionStore::addAssetRefs),
  /// so that deleting another session that uses the same bytes does not remove it.
  Expected<StoredImage> putImage(std::string_view bytes, const std::string& name_for_errors,
                                 const std::string& session_id = {});

  /// Deletes a session: its journal and snapshots, and the assets no other session uses
  /// (SessionStore::deleteSession); then it leaves memory and its subscribers get on_removed with
  /// `reason`. Edits racing with it either land before (and are deleted with it) or fail with
  /// kNotFound. kNotFound for an unknown id; kFailedPrecondition while it is being built or when it
  /// is pinned; store errors.
  Status remove(const std::string& id, const std::string& reason);
  /// Keeps a session from remove() and from the session_ttl sweep (the demo session everybody
  /// opens).
  void pin(const std::string& id);
  /// One pass of the session_ttl sweep (the sweeper thread calls it; public for tests): deletes
  /// the sessions idle for longer than session_ttl at `now_ms` (ms since the Unix epoch); returns
  /// how many.
  size_t sweepExpired(int64_t now_ms);

  SessionStore& store() { return *store_; }
  /// True when the store holds max_sessions sessions (create() would be refused).
  bool atSessionLimit();
  const ManagerOptions& options() const { return options_; }
  /// The reader limits every mesh this server reads is held to: max_mesh_faces faces (so a file
  /// declaring more is refused before anything is allocated for it), 3 vertices per face, polygons
  /// of at most 1024 corners.
  MeshReadOptions meshReadOptions() const;
  size_t liveSessions() const;
  uint64_t framesRendered() const { return frames_.load(); }
  /// Seconds each paint took (for /metrics), drained by the caller.
  std::vector<double> takeRenderSeconds();
  /// Waits until every snapshot queued so far is stored and its journal compacted (tests, benchmarks).
  void flushSnapshots();
  struct SnapshotStats {
    uint64_t written = 0;    // snapshots stored
    uint64_t compacted = 0;  // journal entries deleted after them
    uint64_t failed = 0;     // store errors (the journal then stays longer; nothing is lost)
  };
  SnapshotStats snapshotStats() const;
  /// One pass of the lease thread (public for tests): renews the leases of the live sessions whose
  /// last renewal is lease_ttl / 3 old, and unloads (on_moved) those whose renewal was refused or
  /// whose local deadline passed. Returns how many sessions it unloaded.
  size_t renewLeases();
  /// Sessions unloaded because their lease was lost (since the start).
  uint64_t leasesLost() const { return leases_lost_.load(); }

 private:
  friend class LiveSession;
  void requestRender(const std::shared_ptr<LiveSession>& s,
                     std::chrono::steady_clock::time_point due = std::chrono::steady_clock::now());
  void renderLoop();
  Expected<std::shared_ptr<LiveSession>> load(const std::string& id);
  /// Rebuilds `s` (its lease claimed) from the stored record: snapshot, then the journal after it.
  Status loadRecord(const std::shared_ptr<LiveSession>& s, SessionRecord record);
  /// The checks every upload passes before a session is built: not empty, below the session
  /// limit, a readable mesh within max_mesh_faces.
  Expected<Mesh> readUpload(std::string_view mesh_bytes, const std::string& format_hint);
  Expected<std::shared_ptr<LiveSession>> build(Mesh mesh, std::string_view mesh_bytes, const std::string& format_hint,
                                               const std::string& id, TexturingEngine::SetupProgress progress);
  void evictIfNeeded();
  void sweepLoop();
  void leaseLoop();
  /// Releases the lease of `s` (dormant, in memory) when nobody watched or used it for
  /// handoff_idle; true then.
  bool handOff(const std::shared_ptr<LiveSession>& s);
  /// Claims the lease of a dormant `s` again: OK when nobody held it meanwhile (then it is live
  /// again); else `s` is dropped and the caller loads the session from the store.
  Status wake(const std::shared_ptr<LiveSession>& s);
  /// Claims the lease of `s` for this node (session_store.h "Ownership").
  Status claimLease(LiveSession& s);
  /// `s` lost its lease (s->mu_ held, lost_ set): out of memory, subscribers get on_moved.
  void unloadLost(const std::shared_ptr<LiveSession>& s, const std::string& reason);
  /// Queues the release of a lease behind the snapshots queued so far (the last write under it).
  void queueRelease(const std::string& id, const LeaseFence& fence);
  /// Queues `history` to be stored as the snapshot of session `id` (replacing a queued older one).
  struct SnapshotJob {
    std::string id;
    std::weak_ptr<LiveSession> session;  // told the snapshot's size, if still alive
    std::shared_ptr<const EditHistory> history;  // null: only release the lease
    LeaseFence fence;                            // the lease the writes are made under
    bool release = false;                        // release `fence` (after any snapshot)
  };
  void queueSnapshot(SnapshotJob job);
  void snapshotLoop();
  void writeSnapshot(const SnapshotJob& job);  // snapshot thread

  std::shared_ptr<SessionStore> store_;
  ManagerOptions options_;
  mutable std::mutex mu_;
  std::map<std::string, std::shared_ptr<LiveSession>> live_;
  std::map<std::string, std::shared_ptr<std::mutex>> loading_;  // one loader per id
  // Render queue: sessions waiting for a paint, each at most once.
  std::mutex queue_mu_;
  std::condition_variable queue_cv_;
  struct Pending {
    std::weak_ptr<LiveSession> session;
    std::chrono::steady_clock::time_point due;  // not painted before (the settle frame)
  };
  std::deque<Pending> queue_;
  bool stopping_ = false;
  std::vector<std::thread> render_threads_;
  int building_ = 0;                           // createAsync threads running (detached; under mu_)
  std::condition_variable built_cv_;           // the destructor waits for building_ == 0
  std::map<std::string, BuildStatus> builds_;  // under mu_
  // Watchers of running builds (under mu_), by build id then token.
  std::map<std::string, std::map<uint64_t, std::function<void(const BuildStatus&)>>> build_watchers_;
  uint64_t next_watch_token_ = 1;  // under mu_
  void notifyBuild(const std::string& id);  // calls the watchers with the build's status
  std::set<std::string> pinned_;                // under mu_
  std::thread sweeper_;                         // session_ttl > 0
  std::thread leaser_;                          // renews the leases (under queue_mu_ with stopping_)
  std::condition_variable lease_cv_;
  std::atomic<uint64_t> leases_lost_{0};
  std::condition_variable sweep_cv_;            // under queue_mu_ with stopping_
  std::atomic<uint64_t> frames_{0};
  // The snapshot thread and its queue (under snap_mu_), each session at most once.
  mutable std::mutex snap_mu_;
  std::condition_variable snap_cv_;
  std::deque<SnapshotJob> snap_queue_;
  bool snap_busy_ = false, snap_stopping_ = false;
  std::thread snapshotter_;
  SnapshotStats snap_stats_;  // under snap_mu_
  std::mutex seconds_mu_;
  std::vector<double> render_seconds_;
};

/// One session in memory.
class LiveSession : public std::enable_shared_from_this<LiveSession> {
 public:
  const std::string& id() const { return id_; }
  struct EditAck {
    uint64_t revision = 0;
    std::string created;
    bool repeated = false;  // the edit's "request" id was seen: nothing applied, the first answer
  };
  /// Validates, journals (durable), applies; then schedules a frame. Errors leave the session as
  /// it was: kInvalidArgument / kResourceExhausted for a bad edit, kFailedPrecondition for an undo
  /// with nothing to undo, store errors.
  ///
  /// An edit may carry "request": an id the client picks (1 to kMaxRequestIdBytes = 64 bytes). An edit
  /// whose request id is among the session's last kRememberedRequests accepted ones is not
  /// applied again: the answer is the first one's (its revision and created id), `repeated` set.
  /// A client that lost an acknowledgement (a dropped connection, a server restart) can so send
  /// the edit again without adding a second sticker or constraint. The ids are in the journal and
  /// remembered again after a restart.
  ///
  /// Every accepted edit (not a repeat) is broadcast to the subscribers as
  /// {"op": "state", "revision": r, "state": <the state of revision r>, "by": `by`} while the edit
  /// still holds the session: concurrent edits broadcast in revision order, each with exactly its
  /// own revision's state (protocol/README.md "Ordering"). `acknowledge`, when given, is called
  /// with the ack just before that broadcast, under the same lock (so a WebSocket sender gets its
  /// ack before the state its edit made).
  Expected<EditAck> edit(const protocol::Edit& edit, const nlohmann::json& by = "rest",
                         const std::function<void(const EditAck&)>& acknowledge = {});
  /// The same for an edit as JSON: decoded first (protocol::editFromJson), so that a malformed
  /// edit is refused before the session is locked or the store touched.
  Expected<EditAck> edit(const nlohmann::json& edit, const nlohmann::json& by = "rest",
                         const std::function<void(const EditAck&)>& acknowledge = {});
  static constexpr size_t kRememberedRequests = EditHistory::kRememberedRequests;
  uint64_t revision() const;
  SessionState state() const;
  /// A copy of the whole history (states, cursor, merge key, remembered requests), e.g. to compare
  /// a reloaded session with one that never left memory.
  EditHistory history() const;
  nlohmann::json describe() const;  // id, revision, state, mesh size, atlas size, renderer, undo/redo

  /// Paints the current state now, on the calling thread (REST downloads), full resolution; with
  /// the revision of the state it painted (a later edit may be in by the time it returns).
  Expected<RenderedAtlas> renderNow();
  Expected<std::vector<uint8_t>> exportGlb(bool draco);
  Expected<std::string> exportObjZip();
  /// The mesh with the atlas UVs and an empty texture, Draco-compressed GLB (what a client joining
  /// needs to show the model before the first frame).
  Expected<std::vector<uint8_t>> meshGlb();
  /// The mapping of a sticker for overlays (T per vertex), at the current revision.
  Expected<nlohmann::json> mappingJson(const std::string& sticker);

  /// Subscriptions (WebSocket connections); the token unsubscribes.
  uint64_t subscribe(Subscriber s);
  void unsubscribe(uint64_t token);
  /// Asks for a new frame even without an edit (a client joined and latestFrame() is not current).
  void requestFrame();
  /// The last frame painted for subscribers, or null. A client that joins at its revision gets
  /// it alone instead of every subscriber getting a repaint.
  std::shared_ptr<const FrameEvent> latestFrame();
  /// Sends an event to every subscriber (e.g. the new state after an edit).
  void broadcast(const nlohmann::json& event);

 private:
  friend class SessionManager;
  LiveSession(SessionManager* manager, std::string id) : manager_(manager), id_(std::move(id)) {}
  void paintPending();  // render thread
  /// Records the assets of `state` this session has not recorded yet (SessionStore::addAssetRefs);
  /// under mu_.
  Status referenceAssets(const SessionState& state);
  /// Queues a snapshot of the history when the policy asks for one (ManagerOptions::snapshot_*), or
  /// with `unloading` when anything was journaled since the last one; under mu_.
  void maybeSnapshot(bool unloading);

  SessionManager* manager_;
  std::string id_;
  std::string mesh_asset_;
  mutable std::mutex mu_;  // history_, painted_*, last_drag_, settle_, snapshot_revision_, tail_bytes_
  EditHistory history_;    // also remembers the accepted request ids
  uint64_t snapshot_revision_ = 0;  // of the last snapshot stored or queued (0: none)
  size_t tail_bytes_ = 0;           // bytes journaled since then
  std::atomic<size_t> snapshot_bytes_{0};  // size of the last snapshot stored (set by the snapshot thread)
  // The engine paints under engine_mu_ alone, so that edits (mu_) go on while a frame is painted
  // and are coalesced into the next one. Its mesh, atlas and renderer name never change after
  // creation and are read without the lock.
  std::mutex engine_mu_;
  std::unique_ptr<TexturingEngine> engine_;
  // Painting state (under mu_): the revision last painted at full and at preview resolution.
  uint64_t painted_full_ = UINT64_MAX, painted_any_ = UINT64_MAX;
  std::set<std::string> referenced_;  // assets recorded as used by this session (under mu_)
  std::atomic<bool> removed_{false};  // SessionManager::remove() deleted it (set under mu_)
  // Ownership (under mu_): the lease every write is fenced with, when it was last claimed or renewed
  // (the start of that call), and the local deadline after which this node must not serve it.
  LeaseFence lease_;
  std::chrono::steady_clock::time_point lease_renewed_{}, lease_deadline_{};
  std::atomic<bool> lost_{false};  // the lease was lost: unloaded, edits refused (set under mu_)
  std::atomic<bool> dormant_{false};  // in memory, lease released (handoff_idle; set under mu_)
  /// The refusal of an edit after the lease was lost (isLeaseRefusal).
  Status movedStatus() const;
  // Render scheduling (under the manager's queue_mu_): waiting in its queue, being painted by a
  // render thread, and the earliest due time asked for during that paint (max: none).
  bool queued_ = false;
  bool painting_ = false;
  std::chrono::steady_clock::time_point repaint_due_ = std::chrono::steady_clock::time_point::max();
  std::chrono::steady_clock::time_point last_drag_{};
  std::chrono::steady_clock::duration settle_{};  // of the drag in progress (ManagerOptions::max_settle)
  std::mutex sub_mu_;
  std::map<uint64_t, Subscriber> subscribers_;
  std::shared_ptr<const FrameEvent> latest_frame_;  // under sub_mu_
  std::mutex glb_mu_;
  std::vector<uint8_t> mesh_glb_;  // meshGlb(), made once (the mesh and its atlas never change)
  uint64_t next_token_ = 1;
  // steady_clock ticks of the last get() or edit, read by the eviction without the session lock.
  std::atomic<int64_t> last_used_{std::chrono::steady_clock::now().time_since_epoch().count()};
  void touch() { last_used_ = std::chrono::steady_clock::now().time_since_epoch().count(); }
};

/// ManagerOptions::render_threads' default: std::thread::hardware_concurrency(), or fewer when the
/// process's CPU affinity (taskset, a cgroup cpuset) allows fewer; at least 1.
int defaultRenderThreads();

/// 32 lowercase hex digits from the OS's random source: 128-bit, unguessable session ids.
std::string randomSessionId();

}  // namespace flexi::server
