#include "server/app/session_manager.h"

#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <random>

#include "core/atlas/chart_adjacency.h"
#include "core/common/json_parse.h"
#include "core/export/glb_writer.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "protocol/edit_json.h"
#include "protocol/mapping_json.h"
#include "server/app/obj_zip.h"

namespace flexi::server {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

AssetLoader loaderFor(std::shared_ptr<SessionStore> store) {
  return [store](const std::string& id) -> Expected<std::string> {
    auto asset = store->getAsset(id);
    if (!asset) return asset.status();
    return std::move(asset->bytes);
  };
}

MeshSize meshSizeOf(const Mesh& mesh) { return {mesh.numVertices(), mesh.numFaces()}; }

}  // namespace

std::string randomSessionId() {
  std::random_device rd;  // /dev/urandom on Linux
  char out[33];
  for (int k = 0; k < 4; ++k) std::snprintf(out + 8 * k, 9, "%08x", static_cast<unsigned>(rd()));
  return std::string(out, 32);
}

int defaultRenderThreads() {
  int n = static_cast<int>(std::thread::hardware_concurrency());
  cpu_set_t set;
  CPU_ZERO(&set);
  if (::sched_getaffinity(0, sizeof(set), &set) == 0 && CPU_COUNT(&set) > 0)
    n = n > 0 ? std::min(n, CPU_COUNT(&set)) : CPU_COUNT(&set);
  return std::max(1, n);
}

SessionManager::SessionManager(std::shared_ptr<SessionStore> store, ManagerOptions options)
    : store_(std::move(store)), options_(std::move(options)) {
  if (options_.render_threads <= 0) options_.render_threads = defaultRenderThreads();
  for (int k = 0; k < options_.render_threads; ++k) render_threads_.emplace_back([this] { renderLoop(); });
  if (options_.session_ttl.count() > 0) sweeper_ = std::thread([this] { sweepLoop(); });
  snapshotter_ = std::thread([this] { snapshotLoop(); });
  leaser_ = std::thread([this] { leaseLoop(); });
}

SessionManager::~SessionManager() {
  {
    std::unique_lock<std::mutex> lock(mu_);
    built_cv_.wait(lock, [&] { return building_ == 0; });
  }
  {
    std::lock_guard<std::mutex> lock(queue_mu_);
    stopping_ = true;
  }
  queue_cv_.notify_all();
  sweep_cv_.notify_all();
  lease_cv_.notify_all();
  for (std::thread& t : render_threads_) t.join();
  if (sweeper_.joinable()) sweeper_.join();
  leaser_.join();
  // A clean stop: every session in memory gets its snapshot, so the next start replays nothing,
  // and then gives its lease up, so that another node can take it at once.
  {
    std::vector<std::shared_ptr<LiveSession>> live;
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (auto& [id, s] : live_) live.push_back(s);
    }
    for (const auto& s : live) {
      std::lock_guard<std::mutex> lock(s->mu_);
      if (s->lost_) continue;
      if (options_.snapshot_on_unload) s->maybeSnapshot(/*unloading=*/true);
      queueRelease(s->id_, s->lease_);
    }
  }
  {
    std::lock_guard<std::mutex> lock(snap_mu_);
    snap_stopping_ = true;  // the thread drains the queue, then ends
  }
  snap_cv_.notify_all();
  snapshotter_.join();
}

size_t SessionManager::liveSessions() const {
  std::lock_guard<std::mutex> lock(mu_);
  return live_.size();
}

std::vector<double> SessionManager::takeRenderSeconds() {
  std::lock_guard<std::mutex> lock(seconds_mu_);
  return std::exchange(render_seconds_, {});
}

Expected<SessionManager::StoredImage> SessionManager::putImage(std::string_view bytes, const std::string& name,
                                                              const std::string& session_id) {
  if (bytes.empty()) return invalidArgument(name + ": empty upload");
  ImageReadOptions ro;
  ro.max_pixels = options_.texturing.max_image_pixels;
  auto image = readImageFromMemory(
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()), name, ro);
  if (!image) return image.status();
  for (int attempt = 0;; ++attempt) {
    FLEXI_ASSIGN_OR_RETURN(std::string id, store_->putAsset(bytes, "application/octet-stream"));
    if (session_id.empty()) return StoredImage{std::move(id), image->width, image->height};
    // Between putAsset and addAssetRefs, deleting the last other session that used the same bytes
    // takes them away (SessionStore); then they are simply stored again.
    const Status ref = store_->addAssetRefs(session_id, {id});
    if (ref.isOk()) return StoredImage{std::move(id), image->width, image->height};
    if (ref.code() != StatusCode::kNotFound || attempt >= 2 || !store_->loadSession(session_id)) return ref;
  }
}

MeshReadOptions SessionManager::meshReadOptions() const {
  MeshReadOptions ro;
  ro.max_faces = std::min(ro.max_faces, options_.max_mesh_faces);
  ro.max_vertices = std::min(ro.max_vertices, 3 * ro.max_faces + 2);  // more cannot all be used by faces
  // A non-convex polygon costs O(corners²) to triangulate: 1024 corners keep an upload's worst
  // case to a fraction of a second per MB (the readers' default is 10,000).
  ro.max_polygon_corners = std::min(ro.max_polygon_corners, 1024);
  return ro;
}

bool SessionManager::atSessionLimit() {
  auto list = store_->listSessions();
  return list && list->size() >= options_.max_sessions;
}

namespace {

// Nothing to paint on a mesh without area (every face a point or a line): refused as invalid (422)
// whatever the geodesic solver could make of it.
Status checkHasArea(const Mesh& mesh) {
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const auto p = [&](int k) { return mesh.positions.row(mesh.faces(f, k)).transpose().eval(); };
    if (!isDegenerateFace(p(0), p(1), p(2))) return Status::ok();
  }
  return invalidArgument("invalid mesh: all " + std::to_string(mesh.faces.rows()) +
                         " faces are degenerate (zero area or repeated vertices)");
}

}  // namespace

Expected<Mesh> SessionManager::readUpload(std::string_view mesh_bytes, const std::string& format_hint) {
  if (mesh_bytes.empty()) return invalidArgument("the mesh upload is empty");
  if (atSessionLimit())
    return resourceExhausted("this server holds its maximum of " + std::to_string(options_.max_sessions) + " sessions");
  FLEXI_ASSIGN_OR_RETURN(Mesh mesh, readMeshFromMemory(mesh_bytes, format_hint, meshReadOptions()));
  if (mesh.numFaces() > options_.max_mesh_faces)
    return resourceExhausted("the mesh has " + std::to_string(mesh.numFaces()) + " faces; this server takes at most " +
                             std::to_string(options_.max_mesh_faces));
  FLEXI_RETURN_IF_ERROR(checkHasArea(mesh));
  return mesh;
}

Expected<std::shared_ptr<LiveSession>> SessionManager::create(std::string_view mesh_bytes,
                                                              const std::string& format_hint) {
  FLEXI_ASSIGN_OR_RETURN(Mesh mesh, readUpload(mesh_bytes, format_hint));
  return build(std::move(mesh), mesh_bytes, format_hint, randomSessionId(), {});
}

Expected<std::string> SessionManager::createAsync(std::string mesh_bytes, const std::string& format_hint) {
  FLEXI_ASSIGN_OR_RETURN(Mesh mesh, readUpload(mesh_bytes, format_hint));
  const std::string id = randomSessionId();
  std::lock_guard<std::mutex> lock(mu_);
  builds_[id] = BuildStatus{"reading", 0.0, false, Status::ok()};
  ++building_;
  std::thread([this, id, hint = format_hint, bytes = std::move(mesh_bytes), m = std::move(mesh)]() mutable {
    auto progress = [this, &id](const std::string& stage, double f) {
      {
        std::lock_guard<std::mutex> l(mu_);
        BuildStatus& b = builds_[id];
        b.stage = stage;
        b.fraction = std::max(b.fraction, f);
      }
      notifyBuild(id);
    };
    auto s = build(std::move(m), bytes, hint, id, progress);
    {
      std::lock_guard<std::mutex> l(mu_);
      BuildStatus& b = builds_[id];
      b.done = true;
      b.fraction = 1.0;
      b.stage = s ? "ready" : b.stage;
      if (!s) b.error = s.status();
    }
    notifyBuild(id);  // the last call: the watchers join (or report the failure)
    std::lock_guard<std::mutex> l(mu_);
    build_watchers_.erase(id);
    --building_;
    built_cv_.notify_all();
  }).detach();
  return id;
}

std::optional<uint64_t> SessionManager::watchBuild(const std::string& id,
                                                   std::function<void(const BuildStatus&)> fn) {
  BuildStatus now;
  uint64_t token = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = builds_.find(id);
    if (it == builds_.end() || it->second.done) return std::nullopt;
    now = it->second;
    token = next_watch_token_++;
    build_watchers_[id][token] = fn;
  }
  fn(now);
  return token;
}

void SessionManager::unwatchBuild(const std::string& id, uint64_t token) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = build_watchers_.find(id);
  if (it == build_watchers_.end()) return;
  it->second.erase(token);
  if (it->second.empty()) build_watchers_.erase(it);
}

void SessionManager::notifyBuild(const std::string& id) {
  BuildStatus status;
  std::vector<std::function<void(const BuildStatus&)>> watchers;
  {
    std::lock_guard<std::mutex> lock(mu_);
    status = builds_[id];
    if (auto it = build_watchers_.find(id); it != build_watchers_.end())
      for (auto& [token, fn] : it->second) watchers.push_back(fn);
  }
  for (auto& fn : watchers) fn(status);  // without the lock: they send, join, unwatch
}

std::optional<SessionManager::BuildStatus> SessionManager::buildStatus(const std::string& id) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = builds_.find(id);
  if (it == builds_.end()) return std::nullopt;
  return it->second;
}

Expected<std::shared_ptr<LiveSession>> SessionManager::build(Mesh mesh, std::string_view mesh_bytes,
                                                             const std::string& format_hint, const std::string& id,
                                                             TexturingEngine::SetupProgress progress) {
  std::shared_ptr<LiveSession> s(new LiveSession(this, id));
  // The engine first: a mesh it cannot work with is not stored at all.
  auto engine = TexturingEngine::create(std::move(mesh), options_.texturing, loaderFor(store_), std::nullopt, progress);
  if (!engine && engine.status().code() == StatusCode::kFailedPrecondition)  // e.g. every face degenerate
    return invalidArgument("the mesh cannot be textured: " + engine.status().message());
  FLEXI_ASSIGN_OR_RETURN(s->engine_, std::move(engine));
  FLEXI_ASSIGN_OR_RETURN(std::string asset, store_->putAsset(mesh_bytes, "application/octet-stream"));
  s->mesh_asset_ = asset;
  const json meta = {{"mesh", asset}, {"format", format_hint}, {"atlas_size", options_.texturing.atlas_size}};
  FLEXI_RETURN_IF_ERROR(store_->createSession(s->id_, meta.dump()));
  FLEXI_RETURN_IF_ERROR(claimLease(*s));
  for (int attempt = 0;; ++attempt) {
    // A session deleted meanwhile that was the last to use the same mesh bytes takes them with it
    // (SessionStore::addAssetRefs): store them again.
    const Status ref = store_->addAssetRefs(s->id_, {asset});
    if (ref.isOk()) break;
    if (ref.code() != StatusCode::kNotFound || attempt >= 2) return ref;
    FLEXI_RETURN_IF_ERROR(store_->putAsset(mesh_bytes, "application/octet-stream").status());
  }
  s->referenced_.insert(asset);
  if (options_.handoff_idle.count() > 0) {
    // Behind a hashing balancer the creator is often not the node the session's requests go to:
    // let that node claim it at once (see ManagerOptions::handoff_idle).
    std::lock_guard<std::mutex> lock(s->mu_);
    if (store_->releaseLease(s->id_, s->lease_).isOk()) s->dormant_ = true;
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    live_[s->id_] = s;
  }
  evictIfNeeded();
  return s;
}

Status SessionManager::wake(const std::shared_ptr<LiveSession>& s) {
  uint64_t before = 0;
  {
    std::lock_guard<std::mutex> lock(s->mu_);
    before = s->lease_.epoch;
  }
  Status claimed = claimLease(*s);
  std::lock_guard<std::mutex> lock(s->mu_);
  if (claimed.isOk() && s->lease_.epoch == before + 1) {
    s->dormant_ = false;  // nobody held it since our release: memory is the stored state
    return Status::ok();
  }
  s->lost_ = true;
  {
    std::lock_guard<std::mutex> l(mu_);
    if (auto it = live_.find(s->id_); it != live_.end() && it->second == s) live_.erase(it);
  }
  if (!claimed.isOk()) return claimed;
  return failedPrecondition("session " + s->id_ + " was held by another node meanwhile");
}

Expected<std::shared_ptr<LiveSession>> SessionManager::get(const std::string& id) {
  if (id.size() != 32 || id.find_first_not_of("0123456789abcdef") != std::string::npos)
    return notFound("no session " + id);
  std::shared_ptr<std::mutex> loading;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (auto it = live_.find(id); it != live_.end()) {
      if (it->second->removed_) return notFound("no session " + id);  // being deleted
      it->second->touch();
      if (!it->second->dormant_) return it->second;
    }
    auto& m = loading_[id];
    if (!m) m = std::make_shared<std::mutex>();
    loading = m;
  }
  std::lock_guard<std::mutex> one_loader(*loading);
  std::shared_ptr<LiveSession> dormant;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (auto it = live_.find(id); it != live_.end()) {
      if (!it->second->dormant_) return it->second;  // loaded (or woken) while we waited
      dormant = it->second;
    }
  }
  if (dormant) {
    const Status woken = wake(dormant);
    if (woken.isOk() || isLeaseRefusal(woken)) {
      std::lock_guard<std::mutex> lock(mu_);
      loading_.erase(id);
      if (woken.isOk()) return dormant;
      return woken;  // another node holds it now
    }
    // Held by another node meanwhile: what is in memory may be stale; load it from the store.
  }
  auto s = load(id);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (s) live_[id] = *s;
    loading_.erase(id);
  }
  if (s) evictIfNeeded();
  return s;
}

Status SessionManager::claimLease(LiveSession& s) {
  const Clock::time_point started = Clock::now();
  FLEXI_ASSIGN_OR_RETURN(const SessionLease lease, store_->claimLease(s.id_, options_.node_id, options_.lease_ttl));
  std::lock_guard<std::mutex> lock(s.mu_);
  s.lease_ = LeaseFence{lease.owner, lease.epoch};
  s.lease_renewed_ = started;
  // The lease runs lease_ttl from the database's now(), which is after `started`: serving stops
  // well before it can have expired, whatever the store's clock says.
  s.lease_deadline_ = started + options_.lease_ttl * 4 / 5;
  return Status::ok();
}

Expected<std::shared_ptr<LiveSession>> SessionManager::load(const std::string& id) {
  std::shared_ptr<LiveSession> s(new LiveSession(this, id));
  // The lease first: once it is ours, no other node writes, so what we read next is the whole
  // session (a write of the previous owner either committed before our claim or is refused).
  FLEXI_RETURN_IF_ERROR(claimLease(*s));
  auto loaded = [&]() -> Status {
    FLEXI_ASSIGN_OR_RETURN(SessionRecord record, store_->loadSession(id));
    return loadRecord(s, std::move(record));
  }();
  if (!loaded) {
    (void)store_->releaseLease(id, s->lease_);  // best effort: it expires anyway
    return loaded;
  }
  return s;
}

Status SessionManager::loadRecord(const std::shared_ptr<LiveSession>& s, SessionRecord record) {
  const std::string& id = s->id_;
  // Stored text is parsed as carefully as a request: a journal written by an older build may hold
  // what it accepted then.
  json meta = parseJson(record.meta_json).value_or(json());
  if (!meta.is_object() || !meta.contains("mesh") || !meta["mesh"].is_string())
    return parseError("session " + id + ": stored metadata is unreadable");
  FLEXI_ASSIGN_OR_RETURN(Asset mesh_asset, store_->getAsset(meta["mesh"].get<std::string>()));
  FLEXI_ASSIGN_OR_RETURN(Mesh mesh,
                         readMeshFromMemory(mesh_asset.bytes, meta.value("format", ""), meshReadOptions()));
  s->mesh_asset_ = mesh_asset.id;
  TexturingOptions to = options_.texturing;
  to.atlas_size = meta.value("atlas_size", to.atlas_size);
  FLEXI_ASSIGN_OR_RETURN(s->engine_, TexturingEngine::create(std::move(mesh), to, loaderFor(store_)));
  // The newest snapshot, then the entries after it, through the live edit's own path
  // (EditHistory::prepare / commit): the same edits on the same states give the same states.
  const MeshSize size = meshSizeOf(s->engine_->mesh());
  std::set<std::string> used = {mesh_asset.id};
  auto use = [&](const SessionState& state) {
    for (const StickerSpec& sticker : state.stickers)
      for (const std::string* a : {&sticker.image, &sticker.mask})
        if (!a->empty()) used.insert(*a);
  };
  const uint64_t first_stored = record.journal.empty() ? record.last_revision + 1 : record.journal.front().revision;
  if (record.snapshot) {
    auto restored = historyFromSnapshotJson(record.snapshot->state_json);
    if (restored && restored->revision() != record.snapshot->revision)
      restored = parseError("history snapshot: it says revision " + std::to_string(restored->revision()) +
                            ", the store has it as revision " + std::to_string(record.snapshot->revision));
    if (restored) {
      s->history_ = std::move(restored).value();
      s->snapshot_revision_ = record.snapshot->revision;
      s->snapshot_bytes_ = record.snapshot->state_json.size();
    } else if (first_stored != 1) {
      // The entries it covers are compacted away: without it the session cannot be rebuilt.
      return parseError("session " + id + ": the stored snapshot (revision " +
                        std::to_string(record.snapshot->revision) + ") is unreadable and the journal before revision " +
                        std::to_string(first_stored) + " was compacted: " + restored.status().message());
    }
    // Else the journal is whole: replay all of it, as if there were no snapshot.
  }
  if (first_stored > s->history_.revision() + 1)
    return parseError("session " + id + ": the journal starts at revision " + std::to_string(first_stored) +
                      " but the history is at revision " + std::to_string(s->history_.revision()) +
                      " (entries missing)");
  for (size_t k = 0; k < s->history_.stateCount(); ++k) use(s->history_.state(k));
  for (const JournalEntry& e : record.journal) {
    if (e.revision <= s->history_.revision()) continue;  // covered by the snapshot
    auto why = [&](const std::string& what) {
      return parseError("session " + id + ": journal entry " + std::to_string(e.revision) + " does not replay: " + what);
    };
    auto parsed = parseJson(e.edit_json);
    if (!parsed) return why(parsed.status().message());
    auto edit = protocol::editFromJson(*parsed);
    if (!edit) return why(edit.status().message());
    auto prepared = s->history_.prepare(*edit, size, options_.limits);
    if (!prepared) return why(prepared.status().message());
    if (prepared->kind == PreparedEdit::Kind::kRepeat) return why("its request id was answered before");
    s->history_.commit(std::move(prepared).value());
    if (s->history_.revision() != e.revision) return why("the history is at revision " +
                                                          std::to_string(s->history_.revision()));
    s->tail_bytes_ += e.edit_json.size();
    use(s->history_.current());
  }
  if (s->history_.revision() != record.last_revision)
    return parseError("session " + id + ": the journal ends at revision " + std::to_string(s->history_.revision()) +
                      ", the session is at revision " + std::to_string(record.last_revision));
  // Every asset the journal ever used is recorded as this session's (sessions stored before the
  // store kept references get theirs now; for the others this changes nothing).
  // Best effort: an asset that is gone (collected meanwhile) is the sticker's problem at paint
  // time, not a reason to refuse the session.
  for (int attempt = 0; attempt < 3; ++attempt) {
    std::vector<std::string> refs;
    for (const std::string& a : used)
      if (store_->hasAsset(a)) refs.push_back(a);
    if (store_->addAssetRefs(id, refs).isOk()) {
      s->referenced_.insert(refs.begin(), refs.end());
      break;
    }
  }
  {
    // A long tail (a session journaled by a build without snapshots): snapshot it now.
    std::lock_guard<std::mutex> lock(s->mu_);
    s->maybeSnapshot(/*unloading=*/false);
  }
  return Status::ok();
}

void SessionManager::evictIfNeeded() {
  std::vector<std::shared_ptr<LiveSession>> unloaded;
  {
    std::lock_guard<std::mutex> lock(mu_);
    // Idle ones first: journaled, they come back on the next get().
    const int64_t idle_before = (Clock::now() - options_.idle_unload).time_since_epoch().count();
    for (auto it = live_.begin(); it != live_.end();) {
      bool watched;
      {
        std::lock_guard<std::mutex> subs(it->second->sub_mu_);
        watched = !it->second->subscribers_.empty();
      }
      if (!watched && it->second->last_used_.load() < idle_before) {
        unloaded.push_back(it->second);
        it = live_.erase(it);
      } else {
        ++it;
      }
    }
    while (live_.size() > options_.max_live_sessions) {
      auto victim = live_.end();
      for (auto it = live_.begin(); it != live_.end(); ++it) {
        std::lock_guard<std::mutex> subs(it->second->sub_mu_);
        if (!it->second->subscribers_.empty()) continue;
        if (victim == live_.end() || it->second->last_used_.load() < victim->second->last_used_.load()) victim = it;
      }
      if (victim == live_.end()) break;  // every session has someone watching
      unloaded.push_back(victim->second);
      live_.erase(victim);  // journaled: it comes back on the next get()
    }
  }
  // Outside mu_ (an edit holds its session's lock while it queues a snapshot).
  for (const auto& s : unloaded) {
    std::lock_guard<std::mutex> lock(s->mu_);
    if (options_.snapshot_on_unload) s->maybeSnapshot(/*unloading=*/true);
    queueRelease(s->id_, s->lease_);  // after the snapshot: its last write under the lease
  }
}

void SessionManager::queueRelease(const std::string& id, const LeaseFence& fence) {
  if (fence.epoch == 0) return;
  {
    std::lock_guard<std::mutex> lock(snap_mu_);
    snap_queue_.push_back({id, {}, nullptr, fence, /*release=*/true});  // never merged: after any snapshot of id
  }
  snap_cv_.notify_all();
}

size_t SessionManager::renewLeases() {
  std::vector<std::shared_ptr<LiveSession>> live;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& [id, s] : live_) live.push_back(s);
  }
  size_t unloaded = 0;
  for (const auto& s : live) {
    LeaseFence fence;
    {
      std::lock_guard<std::mutex> lock(s->mu_);
      if (s->lost_ || s->removed_ || s->dormant_) continue;
      const Clock::time_point now = Clock::now();
      if (now >= s->lease_deadline_) {
        // Not renewed in time (the store unreachable): stop before the lease can expire.
        s->lost_ = true;
        unloadLost(s, "this node could not renew its lease on the session in time");
        ++unloaded;
        continue;
      }
      if (now - s->lease_renewed_ < options_.lease_ttl / 3) continue;
      fence = s->lease_;
    }
    if (options_.handoff_idle.count() > 0 && handOff(s)) continue;
    const Clock::time_point started = Clock::now();
    Expected<SessionLease> renewed = store_->renewLease(s->id_, fence, options_.lease_ttl);
    std::lock_guard<std::mutex> lock(s->mu_);
    if (s->lost_ || s->removed_ || s->lease_.epoch != fence.epoch) continue;
    if (renewed) {
      s->lease_renewed_ = started;
      s->lease_deadline_ = started + options_.lease_ttl * 4 / 5;
    } else if (isLeaseRefusal(renewed.status()) || renewed.status().code() == StatusCode::kNotFound) {
      s->lost_ = true;
      unloadLost(s, renewed.status().message());
      ++unloaded;
    }
    // Any other failure (the store down for now): the next pass tries again until the deadline.
  }
  return unloaded;
}

bool SessionManager::handOff(const std::shared_ptr<LiveSession>& s) {
  {
    std::lock_guard<std::mutex> subs(s->sub_mu_);
    if (!s->subscribers_.empty()) return false;
  }
  const Clock::time_point used{Clock::duration(s->last_used_.load())};
  if (Clock::now() - used < options_.handoff_idle) return false;
  std::lock_guard<std::mutex> lock(s->mu_);
  if (s->lost_ || s->removed_) return false;
  if (options_.snapshot_on_unload) s->maybeSnapshot(/*unloading=*/true);
  queueRelease(s->id_, s->lease_);  // after the snapshot, its last write under the lease
  s->dormant_ = true;               // the next get() here claims it again (wake)
  return true;
}

void SessionManager::unloadLost(const std::shared_ptr<LiveSession>& s, const std::string& reason) {
  leases_lost_.fetch_add(1);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (auto it = live_.find(s->id_); it != live_.end() && it->second == s) live_.erase(it);
  }
  const std::string why = "session " + s->id_ + " moved to another node (" + reason + "): reconnect";
  std::lock_guard<std::mutex> subs(s->sub_mu_);
  for (auto& [token, sub] : s->subscribers_)
    if (sub.on_moved) sub.on_moved(why);
}

void SessionManager::leaseLoop() {
  // Often enough to renew each lease at lease_ttl / 3 and to notice a passed deadline promptly.
  const auto tick = std::max<std::chrono::milliseconds>(options_.lease_ttl / 10, std::chrono::milliseconds(20));
  std::unique_lock<std::mutex> lock(queue_mu_);
  while (!stopping_) {
    lease_cv_.wait_for(lock, tick);
    if (stopping_) return;
    lock.unlock();
    renewLeases();
    lock.lock();
  }
}

void SessionManager::queueSnapshot(SnapshotJob job) {
  {
    std::lock_guard<std::mutex> lock(snap_mu_);
    bool queued = false;
    for (SnapshotJob& waiting : snap_queue_)
      if (waiting.id == job.id && waiting.history) {  // not written yet: the newer one replaces it
        if (job.history->revision() > waiting.history->revision() || job.fence.epoch > waiting.fence.epoch) {
          waiting.history = job.history;
          waiting.session = job.session;
          waiting.fence = job.fence;
        }
        queued = true;
      }
    if (!queued) snap_queue_.push_back(std::move(job));
  }
  snap_cv_.notify_all();
}

void SessionManager::snapshotLoop() {
  std::unique_lock<std::mutex> lock(snap_mu_);
  for (;;) {
    snap_cv_.wait(lock, [&] { return snap_stopping_ || !snap_queue_.empty(); });
    if (snap_queue_.empty()) return;  // stopping, and everything queued is written
    SnapshotJob job = std::move(snap_queue_.front());
    snap_queue_.pop_front();
    snap_busy_ = true;
    lock.unlock();
    writeSnapshot(job);
    job = {};  // the history's states go here, not under the lock
    lock.lock();
    snap_busy_ = false;
    snap_cv_.notify_all();  // flushSnapshots
  }
}

void SessionManager::writeSnapshot(const SnapshotJob& job) {
  const std::string& id = job.id;
  if (!job.history) {
    if (job.release) (void)store_->releaseLease(id, job.fence);  // it expires anyway
    return;
  }
  const EditHistory& history = *job.history;
  const std::string text = toSnapshotJson(history).dump();
  // Fenced: a node that lost the session meanwhile writes nothing (the new owner snapshots).
  const Status put = store_->putSnapshot(id, history.revision(), text, job.fence);
  if (put.isOk())
    if (auto s = job.session.lock()) s->snapshot_bytes_ = text.size();
  // Deleted meanwhile, or a newer snapshot already stored (by a later load of the same session):
  // nothing to do.
  if (put.code() == StatusCode::kNotFound || put.code() == StatusCode::kFailedPrecondition) return;
  Expected<uint64_t> compacted = put.isOk() ? store_->compactJournal(id, history.revision(), job.fence) : put;
  std::lock_guard<std::mutex> lock(snap_mu_);
  if (put.isOk()) ++snap_stats_.written;
  if (compacted) {
    snap_stats_.compacted += *compacted;
  } else if (compacted.status().code() != StatusCode::kNotFound) {
    // The journal stays as it is (longer than it needs to be); the next snapshot compacts it.
    ++snap_stats_.failed;
  }
}

void SessionManager::flushSnapshots() {
  std::unique_lock<std::mutex> lock(snap_mu_);
  snap_cv_.wait(lock, [&] { return snap_queue_.empty() && !snap_busy_; });
}

SessionManager::SnapshotStats SessionManager::snapshotStats() const {
  std::lock_guard<std::mutex> lock(snap_mu_);
  return snap_stats_;
}

void SessionManager::pin(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  pinned_.insert(id);
}

Status SessionManager::remove(const std::string& id, const std::string& reason) {
  if (id.size() != 32 || id.find_first_not_of("0123456789abcdef") != std::string::npos)
    return notFound("no session " + id);
  std::shared_ptr<std::mutex> loading;
  std::shared_ptr<LiveSession> live;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (pinned_.count(id)) return failedPrecondition("session " + id + " is pinned (the demo session) and cannot be deleted");
    if (auto b = builds_.find(id); b != builds_.end()) {
      if (!b->second.done) return failedPrecondition("session " + id + " is still being built");
      if (!b->second.error.isOk()) {  // a failed build left nothing in the store
        builds_.erase(b);
        return Status::ok();
      }
    }
    auto& m = loading_[id];
    if (!m) m = std::make_shared<std::mutex>();
    loading = m;
  }
  // No load of this id runs meanwhile (get() holds the same mutex while loading), and no edit of
  // the live session is between its checks and its journal append (it holds mu_).
  std::lock_guard<std::mutex> loading_lock(*loading);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (auto it = live_.find(id); it != live_.end()) live = it->second;
  }
  std::unique_lock<std::mutex> edits;
  if (live) {
    edits = std::unique_lock<std::mutex>(live->mu_);
    live->removed_ = true;  // from now on get() answers 404, before the store has forgotten it
  }
  if (Status st = store_->deleteSession(id); !st) {
    if (live) live->removed_ = false;
    return st;
  }
  if (edits.owns_lock()) edits.unlock();
  {
    std::lock_guard<std::mutex> lock(mu_);
    live_.erase(id);
    builds_.erase(id);
    loading_.erase(id);
  }
  if (live) {
    std::lock_guard<std::mutex> subs(live->sub_mu_);
    for (auto& [token, sub] : live->subscribers_)
      if (sub.on_removed) sub.on_removed(reason);
  }
  return Status::ok();
}

size_t SessionManager::sweepExpired(int64_t now_ms) {
  if (options_.session_ttl.count() <= 0) return 0;
  auto list = store_->listSessions();
  if (!list) return 0;  // the store is down: try again at the next sweep
  const int64_t ttl_ms = std::chrono::duration_cast<std::chrono::milliseconds>(options_.session_ttl).count();
  const int64_t wall_ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count();
  const Clock::time_point steady_now = Clock::now();
  size_t removed = 0;
  for (const SessionSummary& summary : *list) {
    int64_t last_ms = summary.last_activity_ms;  // the last edit (the store's clock)
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (pinned_.count(summary.id)) continue;
      if (auto it = live_.find(summary.id); it != live_.end()) {
        // In memory: being watched, or used (a GET, a join, a download) since, counts as activity.
        std::lock_guard<std::mutex> subs(it->second->sub_mu_);
        if (!it->second->subscribers_.empty()) continue;
        const Clock::time_point used{Clock::duration(it->second->last_used_.load())};
        last_ms = std::max(
            last_ms, wall_ms - std::chrono::duration_cast<std::chrono::milliseconds>(steady_now - used).count());
      }
    }
    if (last_ms > now_ms - ttl_ms) continue;
    const auto ttl_s = std::to_string(options_.session_ttl.count());
    if (remove(summary.id, "expired: idle for longer than the session TTL (" + ttl_s + " s)").isOk()) ++removed;
  }
  return removed;
}

void SessionManager::sweepLoop() {
  const auto interval = std::min<std::chrono::milliseconds>(
      std::chrono::duration_cast<std::chrono::milliseconds>(options_.session_ttl) / 10, std::chrono::minutes(1));
  std::unique_lock<std::mutex> lock(queue_mu_);
  while (!stopping_) {
    sweep_cv_.wait_for(lock, std::max(interval, std::chrono::milliseconds(100)));
    if (stopping_) return;
    lock.unlock();
    const int64_t now_ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
            .count();
    sweepExpired(now_ms);
    lock.lock();
  }
}

void SessionManager::requestRender(const std::shared_ptr<LiveSession>& s, Clock::time_point due) {
  {
    std::lock_guard<std::mutex> lock(queue_mu_);
    if (s->painting_) {
      // Being painted: no second render thread may take it (it would wait for the engine while
      // other sessions wait for a thread). The render thread queues it once the paint is done.
      s->repaint_due_ = std::min(s->repaint_due_, due);
      return;
    }
    if (s->queued_) {
      // Already waiting: an edit makes a delayed (settle) entry due now.
      for (Pending& p : queue_)
        if (p.session.lock() == s && due < p.due) p.due = due;
    } else {
      s->queued_ = true;
      queue_.push_back({s, due});
    }
  }
  queue_cv_.notify_one();
}

void SessionManager::renderLoop() {
  // Painting is the server's bulk work: below the transport's I/O threads (ServerOptions::worker_nice).
  if (options_.render_nice > 0)
    ::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), options_.render_nice);
  std::unique_lock<std::mutex> lock(queue_mu_);
  for (;;) {
    if (stopping_) return;
    // Of the entries that are due, the one due longest (oldest dirty first; ties in queue order),
    // else wait for the earliest (or for a new one). A session painted again re-enters with the
    // end of its paint as its due time (below), so under load every dirty session is painted once
    // before any is painted twice: round-robin, whatever rate each one's clients edit at.
    auto next = queue_.end();
    Clock::time_point earliest = Clock::time_point::max();
    const Clock::time_point now = Clock::now();
    for (auto it = queue_.begin(); it != queue_.end(); ++it) {
      if (it->due <= now) {
        if (next == queue_.end() || it->due < next->due) next = it;
      } else {
        earliest = std::min(earliest, it->due);
      }
    }
    if (next == queue_.end()) {
      if (earliest == Clock::time_point::max()) {
        queue_cv_.wait(lock);
      } else {
        queue_cv_.wait_until(lock, earliest);
      }
      continue;
    }
    std::shared_ptr<LiveSession> s = next->session.lock();
    queue_.erase(next);
    if (!s) continue;
    s->queued_ = false;
    s->painting_ = true;  // requests from now on are kept in repaint_due_
    lock.unlock();
    s->paintPending();
    lock.lock();
    s->painting_ = false;
    if (s->repaint_due_ != Clock::time_point::max()) {
      // Edited during its paint: behind every session that waited meanwhile.
      s->queued_ = true;
      queue_.push_back({s, std::max(s->repaint_due_, Clock::now())});
      s->repaint_due_ = Clock::time_point::max();
      queue_cv_.notify_one();
    }
  }
}

// ---------------------------------------------------------------------------------------------

Expected<LiveSession::EditAck> LiveSession::edit(const json& edit, const json& by,
                                                 const std::function<void(const EditAck&)>& acknowledge) {
  FLEXI_ASSIGN_OR_RETURN(const protocol::Edit decoded, protocol::editFromJson(edit));
  return this->edit(decoded, by, acknowledge);
}

Expected<LiveSession::EditAck> LiveSession::edit(const protocol::Edit& original, const json& by,
                                                 const std::function<void(const EditAck&)>& acknowledge) {
  std::lock_guard<std::mutex> lock(mu_);
  if (removed_) return notFound("session " + id_ + " was deleted");
  if (lost_ || dormant_) return movedStatus();
  if (Clock::now() >= lease_deadline_) {
    // The lease thread did not renew it in time: no write after the local deadline.
    lost_ = true;
    manager_->unloadLost(shared_from_this(), "this node could not renew its lease on the session in time");
    return movedStatus();
  }
  touch();
  // The one edit path (the journal's replay in SessionManager::load takes it too).
  FLEXI_ASSIGN_OR_RETURN(PreparedEdit prepared,
                         history_.prepare(original, meshSizeOf(engine_->mesh()), manager_->options().limits));
  if (prepared.kind == PreparedEdit::Kind::kRepeat) return EditAck{prepared.first.revision, prepared.first.created, true};
  // Before the journal: once the edit is acknowledged, deleting another session that uses the
  // same photo must not take it away.
  if (prepared.kind == PreparedEdit::Kind::kApply) FLEXI_RETURN_IF_ERROR(referenceAssets(prepared.outcome.state));
  const std::string journal_text = protocol::toJson(prepared.edit).dump();
  Expected<uint64_t> appended = manager_->store().append(id_, history_.revision(), journal_text, lease_);
  if (!appended && isLeaseRefusal(appended.status())) {
    // Fenced off: another node holds the session now. Nothing was written; stop serving it here.
    lost_ = true;
    manager_->unloadLost(shared_from_this(), appended.status().message());
    return movedStatus();
  }
  FLEXI_ASSIGN_OR_RETURN(const uint64_t journaled, std::move(appended));
  const bool drag = prepared.drag;
  tail_bytes_ += journal_text.size();
  const EditAnswer answer = history_.commit(std::move(prepared));
  FLEXI_ASSERT(answer.revision == journaled, "journal and history revisions diverged");
  if (drag) {
    const Clock::time_point now = Clock::now();
    const ManagerOptions& o = manager_->options();
    const Clock::duration since = now - last_drag_;
    settle_ = since < o.max_settle ? std::clamp<Clock::duration>(since * 3 / 2, o.settle, o.max_settle)
                                   : Clock::duration(o.settle);
    last_drag_ = now;
  }
  const EditAck ack{answer.revision, answer.created, false};
  // Still under mu_: edits are serialized here, so their broadcasts are in revision order, and the
  // state is this revision's, not a later one's.
  if (acknowledge) acknowledge(ack);
  broadcast({{"op", "state"}, {"revision", ack.revision}, {"state", toJson(history_.current())}, {"by", by}});
  manager_->requestRender(shared_from_this());
  maybeSnapshot(/*unloading=*/false);  // after the ack: the copy is cheap, the write is not here
  return ack;
}

void LiveSession::maybeSnapshot(bool unloading) {
  if (removed_) return;
  const ManagerOptions& o = manager_->options();
  const uint64_t since = history_.revision() - snapshot_revision_;
  if (since == 0) return;
  const double relative = o.snapshot_tail_fraction * static_cast<double>(snapshot_bytes_.load());
  const bool due =
      (unloading && o.snapshot_on_unload) || (o.snapshot_every_revisions > 0 && since >= o.snapshot_every_revisions) ||
      (o.snapshot_tail_bytes > 0 && tail_bytes_ >= o.snapshot_tail_bytes) ||
      (o.snapshot_tail_fraction > 0 && tail_bytes_ >= o.snapshot_min_tail_bytes &&
       static_cast<double>(tail_bytes_) >= relative);
  if (!due) return;
  if (lost_) return;  // the new owner snapshots
  snapshot_revision_ = history_.revision();
  tail_bytes_ = 0;
  manager_->queueSnapshot({id_, weak_from_this(), std::make_shared<const EditHistory>(history_), lease_, false});
}

Status LiveSession::movedStatus() const {
  return failedPrecondition(std::string(kLeaseRefusedPrefix) + "session " + id_ +
                            " is no longer served by this node (its lease was lost): reconnect, the balancer routes "
                            "to the node that owns it now");
}

EditHistory LiveSession::history() const {
  std::lock_guard<std::mutex> lock(mu_);
  return history_;
}

Status LiveSession::referenceAssets(const SessionState& state) {
  std::vector<std::string> fresh;
  SessionStore& store = manager_->store();
  for (const StickerSpec& sticker : state.stickers)
    for (const std::string* a : {&sticker.image, &sticker.mask})
      if (!a->empty() && !referenced_.count(*a) &&
          std::find(fresh.begin(), fresh.end(), *a) == fresh.end() && store.hasAsset(*a))
        fresh.push_back(*a);
  if (fresh.empty()) return Status::ok();
  FLEXI_RETURN_IF_ERROR(store.addAssetRefs(id_, fresh));
  referenced_.insert(fresh.begin(), fresh.end());
  return Status::ok();
}

uint64_t LiveSession::revision() const {
  std::lock_guard<std::mutex> lock(mu_);
  return history_.revision();
}

SessionState LiveSession::state() const {
  std::lock_guard<std::mutex> lock(mu_);
  return history_.current();
}

json LiveSession::describe() const {
  // What each mapping mode needs, so that clients keep no copy of the engine's rules.
  json modes = json::object();
  for (const MappingMode m : kAllMappingModes) modes[toString(m)] = {{"min_constraints", minimumConstraints(m)}};
  std::lock_guard<std::mutex> lock(mu_);
  const Atlas& atlas = engine_->atlas();
  return {
      {"id", id_},
      {"revision", history_.revision()},
      {"state", toJson(history_.current())},
      {"can_undo", history_.canUndo()},
      {"can_redo", history_.canRedo()},
      {"mesh",
       {{"asset", mesh_asset_}, {"vertices", engine_->mesh().numVertices()}, {"faces", engine_->mesh().numFaces()}}},
      {"atlas",
       {{"width", atlas.width},
        {"height", atlas.height},
        {"charts", atlas.stats.charts},
        {"generated", atlas.stats.generated}}},
      {"renderer", engine_->rendererName()},
      {"modes", std::move(modes)}};
}

void LiveSession::requestFrame() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    painted_full_ = painted_any_ = UINT64_MAX;
  }
  manager_->requestRender(shared_from_this());
}

void LiveSession::paintPending() {
  {
    // Frames are for subscribers; REST downloads paint their own (renderNow), and a client that
    // joins asks for one (requestFrame).
    std::lock_guard<std::mutex> subs(sub_mu_);
    if (subscribers_.empty()) return;
  }
  std::unique_lock<std::mutex> lock(mu_);
  const uint64_t rev = history_.revision();
  const Clock::duration settle = std::max<Clock::duration>(settle_, manager_->options().settle);
  const bool dragging = Clock::now() - last_drag_ < settle;
  if (rev == painted_full_) return;
  if (dragging && rev == painted_any_) {
    // Its preview is out, but the settle frame may have been folded into this (earlier) entry
    // by requestRender: ask for it again, due when the drag counts as settled.
    const Clock::time_point settled = last_drag_ + settle;
    lock.unlock();
    manager_->requestRender(shared_from_this(), settled);
    return;
  }
  const SessionState state = history_.current();
  lock.unlock();
  Expected<AtlasFrame> frame = [&] {
    std::lock_guard<std::mutex> engine(engine_mu_);
    return engine_->render(state.stickers, dragging);
  }();
  lock.lock();
  painted_any_ = rev;
  if (frame && !frame->preview) painted_full_ = rev;
  lock.unlock();
  if (!frame) {
    const json event = {{"op", "error"}, {"status", 500}, {"message", "painting failed: " + frame.status().message()}};
    std::lock_guard<std::mutex> subs(sub_mu_);
    for (auto& [token, s] : subscribers_)
      if (s.on_event) s.on_event(event);
    return;
  }
  manager_->frames_.fetch_add(1);
  {
    std::lock_guard<std::mutex> l(manager_->seconds_mu_);
    if (manager_->render_seconds_.size() < 100000) manager_->render_seconds_.push_back(frame->seconds);
  }
  {
    // Encoded before the subscribers' lock is taken: edits broadcast their state under it, and a
    // full frame's PNG takes milliseconds.
    ImageWriteOptions wo;
    wo.format = frame->preview ? ImageFileFormat::kJpeg : ImageFileFormat::kPng;
    wo.png_compression = manager_->options().frame_png_compression;
    wo.png_fast = manager_->options().frame_png_fast;
    wo.jpeg_quality = manager_->options().preview_jpeg_quality;
    auto bytes = encodeImage(frame->atlas, wo);
    std::lock_guard<std::mutex> subs(sub_mu_);
    if (!subscribers_.empty()) {
      if (bytes) {
        auto event = std::make_shared<FrameEvent>();
        event->revision = rev;
        event->width = frame->width;
        event->height = frame->height;
        event->preview = frame->preview;
        event->painted_texels = frame->painted_texels;
        event->seconds = frame->seconds;
        event->stickers = frame->stickers;
        event->encoded.assign(reinterpret_cast<const char*>(bytes->data()), bytes->size());
        event->jpeg = frame->preview;
        for (auto& [token, s] : subscribers_)
          if (s.on_frame) s.on_frame(*event);
        latest_frame_ = std::move(event);
      }
    }
  }
  // A full-resolution frame once the drag settles (unless an edit comes first).
  if (dragging) {
    manager_->requestRender(shared_from_this(), Clock::now() + settle);
  } else {
    // Sent: now ready the engine for the next drag, so that its first preview costs about what
    // the others do (on the demo's mug 40 ms otherwise, paid by the drag's first step).
    std::lock_guard<std::mutex> engine(engine_mu_);
    engine_->prepareDrags();
  }
}

Expected<RenderedAtlas> LiveSession::renderNow() {
  RenderedAtlas out;
  SessionState s;
  {
    std::lock_guard<std::mutex> lock(mu_);
    out.revision = history_.revision();
    s = history_.current();
  }
  std::lock_guard<std::mutex> engine(engine_mu_);
  FLEXI_ASSIGN_OR_RETURN(out.frame, engine_->render(s.stickers, false));
  return out;
}

Expected<std::vector<uint8_t>> LiveSession::exportGlb(bool draco) {
  const SessionState s = state();
  std::lock_guard<std::mutex> engine(engine_mu_);
  return engine_->exportGlb(s.stickers, {.draco = draco});
}

Expected<std::string> LiveSession::exportObjZip() {
  const SessionState s = state();
  std::lock_guard<std::mutex> engine(engine_mu_);
  FLEXI_ASSIGN_OR_RETURN(Image8 image, engine_->fullAtlas(s.stickers));
  return texturedObjZip(engine_->mesh(), engine_->atlas(), image);
}

std::shared_ptr<const FrameEvent> LiveSession::latestFrame() {
  std::lock_guard<std::mutex> subs(sub_mu_);
  return latest_frame_;
}

Expected<std::vector<uint8_t>> LiveSession::meshGlb() {
  // Every client that joins needs it, and a Draco encode of a large mesh takes tens of ms: once.
  std::lock_guard<std::mutex> lock(glb_mu_);
  if (!mesh_glb_.empty()) return mesh_glb_;
  Image8 grey;
  grey.width = grey.height = 1;
  grey.rgba = {128, 128, 128, 255};
  FLEXI_ASSIGN_OR_RETURN(std::vector<uint8_t> png, encodeImage(grey));
  GlbOptions go;
  go.draco = true;
  go.vertex_ids = true;  // the client maps raycast faces and per-vertex data back to the mesh
  const Atlas& atlas = engine_->atlas();
  FLEXI_ASSIGN_OR_RETURN(mesh_glb_, writeTexturedGlb(engine_->mesh(), atlas.uvs, atlas.face_uvs,
                                                     EncodedImage{std::move(png), "image/png"}, go));
  return mesh_glb_;
}

Expected<json> LiveSession::mappingJson(const std::string& sticker) {
  uint64_t rev = 0;
  SessionState s;
  {
    std::lock_guard<std::mutex> lock(mu_);
    rev = history_.revision();
    s = history_.current();
  }
  bool known = false;
  for (const StickerSpec& x : s.stickers) known = known || x.id == sticker;
  if (!known) return notFound("no sticker \"" + sticker + "\" in this session");
  std::lock_guard<std::mutex> engine(engine_mu_);
  // The engine's mappings are those of the last state it painted: bring it to this one.
  FLEXI_RETURN_IF_ERROR(engine_->render(s.stickers, true).status());
  const Mapping* m = engine_->mapping(sticker);
  if (!m) return failedPrecondition("sticker \"" + sticker + "\" has no mapping yet (too few constraints?)");
  json out = json::parse(protocol::toJson(*m).dump());
  out["revision"] = rev;
  out["sticker"] = sticker;
  return out;
}

void LiveSession::broadcast(const json& event) {
  std::lock_guard<std::mutex> lock(sub_mu_);
  for (auto& [token, s] : subscribers_)
    if (s.on_event) s.on_event(event);
}

uint64_t LiveSession::subscribe(Subscriber s) {
  std::lock_guard<std::mutex> lock(sub_mu_);
  const uint64_t token = next_token_++;
  subscribers_[token] = std::move(s);
  return token;
}

void LiveSession::unsubscribe(uint64_t token) {
  std::lock_guard<std::mutex> lock(sub_mu_);
  subscribers_.erase(token);
}

}  // namespace flexi::server
