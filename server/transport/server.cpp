#include "server/transport/server.h"

#include <boost/asio/bind_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <condition_variable>
#include <csignal>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>
#include <unordered_map>

namespace flexi::server {

namespace beast = boost::beast;
namespace net = boost::asio;
namespace websocket = beast::websocket;
using error_code = boost::system::error_code;
using Clock = std::chrono::steady_clock;

TransportMetricsSnapshot TransportMetrics::snapshot() const {
  TransportMetricsSnapshot s;
  s.open_connections = open_connections.load(std::memory_order_relaxed);
  s.open_websockets = open_websockets.load(std::memory_order_relaxed);
  s.total_connections = total_connections.load(std::memory_order_relaxed);
  s.total_requests = total_requests.load(std::memory_order_relaxed);
  s.total_websockets = total_websockets.load(std::memory_order_relaxed);
  s.ws_messages_in = ws_messages_in.load(std::memory_order_relaxed);
  s.ws_messages_out = ws_messages_out.load(std::memory_order_relaxed);
  s.rejected_400 = rejected_400.load(std::memory_order_relaxed);
  s.rejected_403 = rejected_403.load(std::memory_order_relaxed);
  s.rejected_408 = rejected_408.load(std::memory_order_relaxed);
  s.rejected_413 = rejected_413.load(std::memory_order_relaxed);
  s.rejected_431 = rejected_431.load(std::memory_order_relaxed);
  s.rejected_503 = rejected_503.load(std::memory_order_relaxed);
  s.rejected_429 = rejected_429.load(std::memory_order_relaxed);
  s.budget_closes = budget_closes.load(std::memory_order_relaxed);
  s.ws_queued_bytes = ws_queued_bytes.load(std::memory_order_relaxed);
  s.handler_errors = handler_errors.load(std::memory_order_relaxed);
  s.ws_too_big_closes = ws_too_big_closes.load(std::memory_order_relaxed);
  s.slow_client_closes = slow_client_closes.load(std::memory_order_relaxed);
  s.rate_limited_messages = rate_limited_messages.load(std::memory_order_relaxed);
  s.ws_queue_depth_max = ws_queue_depth_max.load(std::memory_order_relaxed);
  return s;
}

void TransportMetrics::noteQueueDepth(std::uint64_t depth) {
  std::uint64_t seen = ws_queue_depth_max.load(std::memory_order_relaxed);
  while (depth > seen && !ws_queue_depth_max.compare_exchange_weak(seen, depth, std::memory_order_relaxed)) {
  }
}

namespace {

std::string_view ssv(beast::string_view s) { return {s.data(), s.size()}; }

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

void bump(std::atomic<std::uint64_t>& counter) { counter.fetch_add(1, std::memory_order_relaxed); }

/// Lowers the calling worker thread's priority by `nice` the first time it runs a handler
/// (ServerOptions::worker_nice; Linux nice values are per thread). Asio's thread_pool has no
/// thread-start hook, so every task posted to the pool calls this first: one thread_local test.
void lowerWorkerPriority(int nice) {
  thread_local bool done = false;
  if (done || nice <= 0) return;
  done = true;
  ::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), nice);
}

/// The transport's own error answers: RFC 9457 problem details, Connection: close.
Response problem(unsigned version, http::status status, std::string_view detail) {
  Response res{status, version};
  res.set(http::field::content_type, "application/problem+json");
  res.set(http::field::cache_control, "no-store");
  std::string title(ssv(http::obsolete_reason(status)));
  // detail and title are the transport's own fixed ASCII texts: no JSON escaping needed beyond quotes.
  std::string clean(detail);
  std::replace(clean.begin(), clean.end(), '"', '\'');
  res.body() = "{\"type\":\"about:blank\",\"title\":\"" + title + "\",\"status\":" +
               std::to_string(static_cast<unsigned>(status)) + ",\"detail\":\"" + clean + "\"}\n";
  res.keep_alive(false);
  res.prepare_payload();
  return res;
}

bool isHttpParseError(const error_code& ec) {
  return ec.category() == http::make_error_code(http::error::bad_method).category();
}

/// Client went away or we tore the socket down: nothing to answer.
bool isDisconnect(const error_code& ec) {
  return ec == http::error::end_of_stream || ec == http::error::partial_message || ec == net::error::eof ||
         ec == net::error::connection_reset || ec == net::error::operation_aborted || ec == net::error::broken_pipe ||
         ec == beast::error::timeout || ec == net::error::bad_descriptor;
}

/// Base of the per-connection session objects, for stop().
class SessionBase {
 public:
  virtual ~SessionBase() = default;
  /// Posts the start of a graceful shutdown to the session's strand.
  virtual void beginShutdown() = 0;
  /// Posts tearing the socket down to the session's strand.
  virtual void forceClose() = 0;
  /// Bytes in the outbound WebSocket queue now (0 for HTTP); readable from any thread.
  virtual std::size_t queuedBytes() const { return 0; }
  /// Posts closing it as too slow to keep the global outbound budget (WebSockets only). Returns
  /// false when it is closing already (or is no WebSocket).
  virtual bool shed() { return false; }
  virtual bool isShedding() const { return false; }
};

class Listener;

}  // namespace

struct Server::Impl {
  ServerOptions options;
  HttpHandler http;
  std::shared_ptr<WebSocketHandler> ws;
  TransportMetrics metrics;

  // Live sessions, for stop(). Guarded by mutex; cv signals "a session went away" and stop requests.
  std::mutex mutex;
  std::condition_variable cv;
  std::unordered_map<std::uint64_t, std::weak_ptr<SessionBase>> sessions;
  bool stopping = false;        // under mutex: stop() has begun
  bool stop_requested = false;  // under mutex: requestStop() / signal / stop()
  std::atomic<bool> stopping_flag{false};
  std::atomic<std::uint64_t> next_id{1};

  // Per-address accounting (max_connections_per_address, max_websockets_per_address).
  struct AddressCount {
    std::size_t connections = 0, websockets = 0;
  };
  std::mutex address_mutex;
  std::unordered_map<std::string, AddressCount> per_address;  // key: the address's text
  std::vector<net::ip::address> trusted_proxies;              // parsed at start()

  bool isTrustedProxy(const net::ip::address& a) const {
    return std::find(trusted_proxies.begin(), trusted_proxies.end(), a) != trusted_proxies.end();
  }
  /// Counts one more connection (websocket = false) or WebSocket from `key`; false (and nothing
  /// counted) when that would pass `limit` (0 = unlimited).
  bool acquireAddress(const std::string& key, bool websocket, std::size_t limit) {
    std::lock_guard lock(address_mutex);
    AddressCount& c = per_address[key];
    std::size_t& n = websocket ? c.websockets : c.connections;
    if (limit != 0 && n >= limit) {
      if (c.connections == 0 && c.websockets == 0) per_address.erase(key);
      return false;
    }
    ++n;
    return true;
  }
  void releaseAddress(const std::string& key, bool websocket) {
    std::lock_guard lock(address_mutex);
    auto it = per_address.find(key);
    if (it == per_address.end()) return;
    std::size_t& n = websocket ? it->second.websockets : it->second.connections;
    if (n > 0) --n;
    if (it->second.connections == 0 && it->second.websockets == 0) per_address.erase(it);
  }

  /// The global outbound budget is spent and `self` (queue of `self_bytes` with the new message)
  /// asks for room: closes the WebSocket with the largest queue unless that is `self`. True when
  /// `self` is the slowest (the caller closes itself).
  bool shedSlowest(std::uint64_t self, std::size_t self_bytes) {
    std::shared_ptr<SessionBase> victim;
    std::size_t most = self_bytes;
    {
      std::lock_guard lock(mutex);
      for (auto& [id, weak] : sessions) {
        if (id == self) continue;
        auto s = weak.lock();
        if (!s || s->isShedding()) continue;  // closing already: its queue is being dropped
        const std::size_t q = s->queuedBytes();
        if (q > most) {
          most = q;
          victim = std::move(s);
        }
      }
    }
    if (!victim) return true;
    victim->shed();
    return false;
  }

  std::mutex lifecycle_mutex;  // start() vs stop()
  enum class State { kNew, kRunning, kStopped } state = State::kNew;
  tcp::endpoint endpoint;

  // Declaration order is destruction order reversed: the worker pool outlives the io_context
  // (sessions destroyed with the io_context's pending handlers hold strands on the pool), and the
  // I/O objects (listener, signals) die before the io_context.
  std::unique_ptr<net::thread_pool> pool;
  net::io_context ioc;
  std::optional<net::executor_work_guard<net::io_context::executor_type>> work;
  std::shared_ptr<Listener> listener;
  std::unique_ptr<net::signal_set> signals;
  std::vector<std::thread> io_threads;

  Impl(ServerOptions o, HttpHandler h, std::shared_ptr<WebSocketHandler> w)
      : options(std::move(o)), http(std::move(h)), ws(std::move(w)), ioc(std::max(1, options.io_threads)) {}

  /// Returns true when stop() has already begun (the session should wind down at once).
  bool registerSession(std::uint64_t id, std::weak_ptr<SessionBase> session) {
    std::lock_guard lock(mutex);
    sessions.emplace(id, std::move(session));
    return stopping;
  }
  void unregisterSession(std::uint64_t id) {
    std::lock_guard lock(mutex);
    sessions.erase(id);
    if (sessions.empty()) cv.notify_all();
  }
  std::vector<std::shared_ptr<SessionBase>> liveSessions() {
    std::lock_guard lock(mutex);
    std::vector<std::shared_ptr<SessionBase>> out;
    for (auto& [id, weak] : sessions)
      if (auto s = weak.lock()) out.push_back(std::move(s));
    return out;
  }
  bool waitForNoSessions(std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex);
    return cv.wait_for(lock, timeout, [&] { return sessions.empty(); });
  }
  bool isStopping() const { return stopping_flag.load(std::memory_order_acquire); }

  Status start();
  void stop();
};

namespace {

/// Counts one open TCP connection for as long as it lives (moves from HttpSession to
/// WebSocketSession), in the metrics and, when `address` is not empty, for its client address
/// (counted by the listener already; released here).
class ConnectionSlot {
 public:
  ConnectionSlot(Server::Impl& s, std::string address) : s_(&s), address_(std::move(address)) {
    s_->metrics.open_connections.fetch_add(1);
  }
  ConnectionSlot(ConnectionSlot&& o) noexcept : s_(std::exchange(o.s_, nullptr)), address_(std::move(o.address_)) {}
  ConnectionSlot& operator=(ConnectionSlot&&) = delete;
  ~ConnectionSlot() {
    if (!s_) return;
    s_->metrics.open_connections.fetch_sub(1);
    if (!address_.empty()) s_->releaseAddress(address_, false);
  }

 private:
  Server::Impl* s_;
  std::string address_;
};

/// One WebSocket counted for its client address while it lives.
class WebSocketAddressSlot {
 public:
  WebSocketAddressSlot(Server::Impl& s, std::string address) : s_(&s), address_(std::move(address)) {}
  WebSocketAddressSlot(WebSocketAddressSlot&& o) noexcept
      : s_(std::exchange(o.s_, nullptr)), address_(std::move(o.address_)) {}
  WebSocketAddressSlot& operator=(WebSocketAddressSlot&&) = delete;
  ~WebSocketAddressSlot() {
    if (s_) s_->releaseAddress(address_, true);
  }

 private:
  Server::Impl* s_;
  std::string address_;
};

//------------------------------------------------------------------------------------------------
// WebSocket

class WebSocketSession;

/// The application's handle (see Connection). Holds the session weakly: keeping a handle does
/// not keep the socket.
class ConnectionHandle final : public Connection {
 public:
  ConnectionHandle(std::uint64_t id, tcp::endpoint remote, Request upgrade, std::string subprotocol)
      : id_(id), remote_(std::move(remote)), upgrade_(std::move(upgrade)), subprotocol_(std::move(subprotocol)) {}

  void send(std::string payload, bool binary) override;
  void close(std::uint16_t code, std::string reason) override;
  std::uint64_t id() const override { return id_; }
  const tcp::endpoint& remoteEndpoint() const override { return remote_; }
  const Request& upgradeRequest() const override { return upgrade_; }
  const std::string& subprotocol() const override { return subprotocol_; }
  bool isOpen() const override { return open_.load(std::memory_order_acquire); }

  std::weak_ptr<WebSocketSession> session;
  std::atomic<bool> open_{false};

 private:
  std::uint64_t id_;
  tcp::endpoint remote_;
  Request upgrade_;
  std::string subprotocol_;
};

class WebSocketSession final : public SessionBase, public std::enable_shared_from_this<WebSocketSession> {
 public:
  WebSocketSession(Server::Impl& server, tcp::socket&& socket, ConnectionSlot slot, WebSocketAddressSlot address_slot,
                   Request upgrade, std::string subprotocol, tcp::endpoint remote)
      : s_(server),
        slot_(std::move(slot)),
        address_slot_(std::move(address_slot)),
        id_(server.next_id.fetch_add(1)),
        ws_(std::move(socket)),
        serial_(net::make_strand(*server.pool)),
        close_timer_(ws_.get_executor()),
        handle_(std::make_shared<ConnectionHandle>(id_, std::move(remote), std::move(upgrade), std::move(subprotocol))),
        tokens_(burst()),
        last_refill_(Clock::now()) {}

  ~WebSocketSession() override {
    if (accepted_) s_.metrics.open_websockets.fetch_sub(1);
    releaseOutbound(queued_bytes_.load(), queue_.size());  // whatever was still queued
    s_.unregisterSession(id_);
  }

  std::size_t queuedBytes() const override { return queued_bytes_.load(std::memory_order_relaxed); }
  bool isShedding() const override { return shedding_.load(); }
  bool shed() override {
    if (shedding_.exchange(true)) return false;
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      if (self->finished_ || self->close_started_) return;
      bump(self->s_.metrics.budget_closes);
      self->tooSlow();
    });
    return true;
  }

  void run() {
    handle_->session = weak_from_this();
    if (s_.registerSession(id_, weak_from_this())) shutdown_pending_ = true;
    const ServerOptions& o = s_.options;
    websocket::stream_base::timeout timeouts{};
    timeouts.handshake_timeout = o.ws_handshake_timeout;
    if (o.ws_idle_timeout.count() > 0) {
      timeouts.idle_timeout = o.ws_idle_timeout;
      timeouts.keep_alive_pings = true;
    } else {
      timeouts.idle_timeout = websocket::stream_base::none();
      timeouts.keep_alive_pings = false;
    }
    // The websocket stream runs its own timers; the tcp_stream's must be off.
    beast::get_lowest_layer(ws_).expires_never();
    ws_.set_option(timeouts);
    ws_.read_message_max(0);  // enforced in onRead (see doRead)
    ws_.set_option(websocket::stream_base::decorator([sub = handle_->subprotocol()](websocket::response_type& res) {
      res.set(http::field::server, "flexistickers");
      if (!sub.empty()) res.set(http::field::sec_websocket_protocol, sub);
    }));
    ws_.async_accept(handle_->upgradeRequest(), beast::bind_front_handler(&WebSocketSession::onAccept, shared_from_this()));
  }

  void beginShutdown() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      if (!self->accepted_) {
        self->shutdown_pending_ = true;
        return;
      }
      self->startClose(websocket::close_code::going_away, "server shutting down", /*drain=*/true);
    });
  }
  void forceClose() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] { self->teardown(); });
  }

  /// From any thread (ConnectionHandle).
  void postSend(std::string payload, bool binary) {
    net::post(ws_.get_executor(), [self = shared_from_this(), payload = std::move(payload), binary]() mutable {
      self->enqueue(std::move(payload), binary);
    });
  }
  void postClose(std::uint16_t code, std::string reason) {
    net::post(ws_.get_executor(), [self = shared_from_this(), code, reason = std::move(reason)]() mutable {
      self->appClose(code, std::move(reason));
    });
  }

 private:
  void enqueue(std::string payload, bool binary) {
    if (finished_ || close_started_ || close_after_drain_ || !accepted_) return;
    const ServerOptions& o = s_.options;
    const std::size_t size = payload.size();
    const std::size_t bytes = queued_bytes_ + size;
    // A single message is always accepted into an empty queue, whatever its size (as far as this
    // connection's own bounds go).
    if (!queue_.empty() && (queue_.size() + 1 > o.ws_max_queue_messages || bytes > o.ws_max_queue_bytes)) {
      tooSlow();
      return;
    }
    // The server-wide budget: over it, the slowest reader goes (this one, or the one shed).
    const std::uint64_t total_bytes = s_.metrics.ws_queued_bytes.fetch_add(size) + size;
    const std::uint64_t total_messages = s_.metrics.ws_queued_messages.fetch_add(1) + 1;
    if (((o.ws_total_queue_bytes != 0 && total_bytes > o.ws_total_queue_bytes) ||
         (o.ws_total_queue_messages != 0 && total_messages > o.ws_total_queue_messages)) &&
        s_.shedSlowest(id_, bytes)) {
      releaseOutbound(size, 1);
      if (!shedding_.exchange(true)) bump(s_.metrics.budget_closes);
      tooSlow();
      return;
    }
    queued_bytes_ = bytes;
    queue_.push_back({std::move(payload), binary});
    s_.metrics.noteQueueDepth(queue_.size());
    if (!writing_) doWrite();
  }

  void appClose(std::uint16_t code, std::string reason) {
    if (reason.size() > 123) reason.resize(123);  // a close frame's payload is at most 125 bytes
    startClose(websocket::close_code(code), std::move(reason), /*drain=*/true);
  }

  static constexpr std::size_t kReadChunk = 64 * 1024;

  struct Outgoing {
    std::string data;
    bool binary;
  };

  double burst() const {
    const ServerOptions& o = s_.options;
    return o.ws_message_burst > 0 ? o.ws_message_burst : std::max(1.0, o.ws_messages_per_second);
  }

  /// Token bucket: true when this message is within the rate.
  bool takeToken() {
    const double rate = s_.options.ws_messages_per_second;
    if (rate <= 0) return true;
    const Clock::time_point now = Clock::now();
    tokens_ = std::min(burst(), tokens_ + std::chrono::duration<double>(now - last_refill_).count() * rate);
    last_refill_ = now;
    if (tokens_ < 1.0) return false;
    tokens_ -= 1.0;
    return true;
  }

  /// Runs `fn(handler)` on this connection's serial executor of the worker pool; a throw closes
  /// the connection with 1011.
  template <typename Fn>
  void toWorker(Fn fn) {
    net::post(serial_, [self = shared_from_this(), fn = std::move(fn)]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      try {
        fn(*self->s_.ws);
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        self->handle_->close(websocket::close_code::internal_error, "internal error");
      }
    });
  }

  void onAccept(error_code ec) {
    if (ec) {
      finished_ = true;  // no onOpen, so no onClose; the socket closes with this object
      return;
    }
    accepted_ = true;
    handle_->open_.store(true, std::memory_order_release);
    s_.metrics.open_websockets.fetch_add(1);
    bump(s_.metrics.total_websockets);
    toWorker([conn = handle()](WebSocketHandler& h) { h.onOpen(conn); });
    if (shutdown_pending_ || s_.isStopping())
      startClose(websocket::close_code::going_away, "server shutting down", /*drain=*/true);
    doRead();
  }

  std::shared_ptr<Connection> handle() const { return handle_; }

  // Messages are read in chunks and the size limit enforced here rather than with Beast's
  // read_message_max: Beast fails an oversize message by sending 1009 and closing the socket with
  // the rest of the client's data unread (its teardown stops after one read), so the client gets a
  // reset instead of the close frame. A regular closing handshake reads up to the client's close.
  void doRead() {
    read_in_flight_ = true;
    ws_.async_read_some(buffer_, kReadChunk, beast::bind_front_handler(&WebSocketSession::onRead, shared_from_this()));
  }

  void onRead(error_code ec, std::size_t) {
    read_in_flight_ = false;
    if (ec) {
      finish(ec);
      return;
    }
    if (close_started_ || close_after_drain_) {  // closing: discard, keep reading until the close completes
      buffer_.consume(buffer_.size());
      doRead();
      return;
    }
    if (buffer_.size() > s_.options.max_ws_message_bytes) {
      buffer_.consume(buffer_.size());
      bump(s_.metrics.ws_too_big_closes);
      // No further read: the close operation reads (and drops) the rest until the client's close.
      startClose(websocket::close_code::too_big, "message too big", /*drain=*/false);
      return;
    }
    if (!ws_.is_message_done()) {
      doRead();
      return;
    }
    bump(s_.metrics.ws_messages_in);
    if (rate_closing_) {  // closing for the rate limit: nothing more reaches the handler
      buffer_.consume(buffer_.size());
      doRead();
      return;
    }
    if (!takeToken()) {
      buffer_.consume(buffer_.size());
      bump(s_.metrics.rate_limited_messages);
      if (s_.options.ws_rate_limit_action == RateLimitAction::kClose) {
        // Through the serial executor: the messages accepted before this one are handled and
        // their answers queued first; then the queue drains and the close goes out.
        rate_closing_ = true;
        net::post(serial_, [self = shared_from_this()] {
          net::post(self->ws_.get_executor(), [self] {
            self->startClose(websocket::close_code::policy_error, "rate limit exceeded", /*drain=*/true);
          });
        });
      } else {
        toWorker([conn = handle()](WebSocketHandler& h) { h.onRateLimited(conn); });
      }
      doRead();
      return;
    }
    std::string payload = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    const bool binary = ws_.got_binary();
    ++pending_in_;
    net::post(serial_, [self = shared_from_this(), payload = std::move(payload), binary]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      try {
        self->s_.ws->onMessage(self->handle_, std::move(payload), binary);
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        self->handle_->close(websocket::close_code::internal_error, "internal error");
      }
      net::post(self->ws_.get_executor(), [self] { self->onMessageHandled(); });
    });
    if (pending_in_ >= std::max<std::size_t>(1, s_.options.ws_max_pending_messages)) {
      read_paused_ = true;  // backpressure: resume when the handler catches up
      return;
    }
    doRead();
  }

  void onMessageHandled() {
    --pending_in_;
    if (read_paused_ && !finished_ && !close_started_) {
      read_paused_ = false;
      doRead();
    }
  }

  void doWrite() {
    writing_ = true;
    Outgoing& m = queue_.front();
    ws_.text(!m.binary);
    ws_.async_write(net::buffer(m.data), beast::bind_front_handler(&WebSocketSession::onWrite, shared_from_this()));
  }

  void onWrite(error_code ec, std::size_t) {
    writing_ = false;
    if (ec) {
      releaseOutbound(queued_bytes_.load(), queue_.size());
      queue_.clear();
      queued_bytes_ = 0;
      teardown();  // the peer is gone or timed out; the read side finishes the session
      return;
    }
    if (queue_.empty()) return;  // finished meanwhile
    bump(s_.metrics.ws_messages_out);
    queued_bytes_ -= queue_.front().data.size();
    releaseOutbound(queue_.front().data.size(), 1);
    queue_.pop_front();
    if (close_started_) return;
    if (!queue_.empty()) {
      doWrite();
    } else if (close_after_drain_) {
      close_after_drain_ = false;
      doClose();
    }
  }

  /// Drops everything not yet on the wire (the message being written stays until its write completes).
  void dropQueued() {
    while (queue_.size() > (writing_ ? 1u : 0u)) {
      queued_bytes_ -= queue_.back().data.size();
      releaseOutbound(queue_.back().data.size(), 1);
      queue_.pop_back();
    }
  }

  /// Gives bytes and messages that left the queue back to the global budget.
  void releaseOutbound(std::size_t bytes, std::size_t messages) {
    s_.metrics.ws_queued_bytes.fetch_sub(bytes);
    s_.metrics.ws_queued_messages.fetch_sub(messages);
  }

  void tooSlow() {
    bump(s_.metrics.slow_client_closes);
    dropQueued();
    startClose(websocket::close_code::policy_error, "client is too slow", /*drain=*/false);
  }

  /// Begins the closing handshake (after the queue drains when `drain`); the first close wins.
  void startClose(websocket::close_code code, std::string reason, bool drain) {
    if (close_started_ || close_after_drain_ || finished_) return;
    handle_->open_.store(false, std::memory_order_release);
    our_close_ = websocket::close_reason(code, reason);
    armCloseTimer();
    if (drain && (writing_ || !queue_.empty())) {
      close_after_drain_ = true;
      return;
    }
    doClose();
  }

  void doClose() {
    close_started_ = true;
    ws_.async_close(*our_close_, beast::bind_front_handler(&WebSocketSession::onCloseSent, shared_from_this()));
  }

  void onCloseSent(error_code ec) {
    // With a read pending, that read completes (error::closed) and finishes the session; without
    // one (reads paused), the close operation did the reading.
    if (!read_in_flight_) finish(ec ? ec : error_code(websocket::error::closed));
  }

  void armCloseTimer() {
    close_timer_.expires_after(s_.options.ws_close_timeout);
    close_timer_.async_wait([weak = weak_from_this()](error_code ec) {
      if (ec) return;
      if (auto self = weak.lock()) self->teardown();
    });
  }

  void teardown() { beast::get_lowest_layer(ws_).close(); }

  void finish(error_code ec) {
    if (finished_) return;
    finished_ = true;
    handle_->open_.store(false, std::memory_order_release);
    close_timer_.cancel();
    dropQueued();
    if (!accepted_) return;
    CloseInfo info;
    if (our_close_) {
      info.code = static_cast<std::uint16_t>(our_close_->code);
      info.reason = std::string(our_close_->reason.c_str());
      if (ec != websocket::error::closed) info.error = ec.message();
    } else if (ec == websocket::error::closed) {
      info.code = static_cast<std::uint16_t>(ws_.reason().code);
      info.reason = std::string(ws_.reason().reason.c_str());
      info.by_peer = true;
    } else {
      info.error = ec.message();
    }
    toWorker([conn = handle(), info = std::move(info)](WebSocketHandler& h) {
      try {
        h.onClose(conn, info);
      } catch (...) {  // nothing left to close
      }
    });
  }

  Server::Impl& s_;
  ConnectionSlot slot_;
  WebSocketAddressSlot address_slot_;
  std::uint64_t id_;
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  net::strand<net::thread_pool::executor_type> serial_;  // this connection's handler calls, in order
  net::steady_timer close_timer_;
  std::shared_ptr<ConnectionHandle> handle_;

  std::deque<Outgoing> queue_;  // front is being written when writing_
  std::atomic<std::size_t> queued_bytes_{0};  // written on the strand, read by shedSlowest
  std::atomic<bool> shedding_{false};         // closing for the global budget
  bool writing_ = false;

  bool accepted_ = false;
  bool shutdown_pending_ = false;   // stop() came before the handshake finished
  bool close_after_drain_ = false;  // close once the queue is empty
  bool close_started_ = false;      // async_close issued
  bool finished_ = false;           // read loop over; onClose posted
  bool read_in_flight_ = false;
  bool read_paused_ = false;
  bool rate_closing_ = false;  // over the rate with RateLimitAction::kClose: close pending
  std::size_t pending_in_ = 0;  // messages posted to the handler, not yet handled
  std::optional<websocket::close_reason> our_close_;

  double tokens_;
  Clock::time_point last_refill_;
};

void ConnectionHandle::send(std::string payload, bool binary) {
  if (!isOpen()) return;
  if (auto s = session.lock()) s->postSend(std::move(payload), binary);
}

void ConnectionHandle::close(std::uint16_t code, std::string reason) {
  if (auto s = session.lock()) s->postClose(code, std::move(reason));
}

//------------------------------------------------------------------------------------------------
// HTTP

class HttpSession final : public SessionBase, public std::enable_shared_from_this<HttpSession> {
 public:
  /// `address` is the client address counted against max_connections_per_address (empty: not
  /// counted); `over_address_limit`: counting it would pass that limit (answer 429 at once).
  HttpSession(Server::Impl& server, tcp::socket&& socket, bool overloaded, std::string address,
              bool over_address_limit)
      : s_(server),
        slot_(server, std::move(address)),
        id_(server.next_id.fetch_add(1)),
        stream_(std::move(socket)),
        read_timer_(stream_.get_executor()),
        overloaded_(overloaded),
        over_address_limit_(over_address_limit) {
    error_code ec;
    remote_ = stream_.socket().remote_endpoint(ec);
  }
  ~HttpSession() override { s_.unregisterSession(id_); }

  void run() {
    if (s_.registerSession(id_, weak_from_this())) shutting_down_ = true;
    if (over_address_limit_) {
      // Without waiting for its request: the point is not to hold a slot for this address.
      net::dispatch(stream_.get_executor(), [self = shared_from_this()] {
        bump(self->s_.metrics.rejected_429);
        Response res = problem(11, http::status::too_many_requests, "too many connections from this address");
        res.set(http::field::retry_after, "1");
        self->sendFinal(std::move(res));
      });
      return;
    }
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::doRead, shared_from_this()));
  }

  void beginShutdown() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      self->shutting_down_ = true;
      // Idle between requests: close now. Mid-request or mid-handler: finish it, then close.
      if (self->reading_ && !self->receivedSome()) self->closeNow();
    });
  }
  void forceClose() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] { self->closeNow(); });
  }

 private:
  bool receivedSome() const { return buffer_.size() > 0 || (parser_ && parser_->got_some()); }

  void doRead() {
    if (shutting_down_ || s_.isStopping()) {
      closeNow();
      return;
    }
    parser_.emplace();
    parser_->header_limit(s_.options.max_header_bytes);
    parser_->body_limit(s_.options.max_body_bytes);
    stream_.expires_never();
    reading_ = true;
    read_timed_out_ = false;
    armReadTimer(served_ == 0 ? std::min(s_.options.first_header_timeout, s_.options.header_timeout)
                              : s_.options.header_timeout);
    http::async_read_header(stream_, buffer_, *parser_,
                            beast::bind_front_handler(&HttpSession::onReadHeader, shared_from_this()));
  }

  void armReadTimer(std::chrono::milliseconds timeout) {
    read_timer_.expires_after(timeout);
    read_timer_.async_wait([weak = weak_from_this()](error_code ec) {
      if (ec) return;
      if (auto self = weak.lock()) self->onReadTimeout();
    });
  }

  // Our own timer instead of tcp_stream's expiry so that the socket survives the timeout and the
  // client can be told 408.
  void onReadTimeout() {
    if (!reading_) return;
    read_timed_out_ = true;
    error_code ec;
    stream_.socket().cancel(ec);
  }

  void onReadHeader(error_code ec, std::size_t) {
    if (read_timed_out_) return onTimedOut();
    if (ec) return onReadError(ec);
    if (overloaded_) {  // answer without reading a body that may be large
      stopReading();
      bump(s_.metrics.rejected_503);
      return sendFinal(problem(parser_->get().version(), http::status::service_unavailable, "too many connections"));
    }
    if (parser_->is_done()) return onRequest();
    const auto& req = parser_->get();
    if (iequals(ssv(req[http::field::expect]), "100-continue")) {
      // The client waits for this before sending the body (curl does for large uploads).
      static const std::string kContinue = "HTTP/1.1 100 Continue\r\n\r\n";
      read_timer_.cancel();
      stream_.expires_after(s_.options.write_timeout);
      net::async_write(stream_, net::buffer(kContinue), [self = shared_from_this()](error_code ec, std::size_t) {
        if (ec) return self->closeNow();
        self->stream_.expires_never();
        self->readBody();
      });
      return;
    }
    readBody();
  }

  void readBody() {
    armReadTimer(s_.options.body_timeout);
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::onReadBody, shared_from_this()));
  }

  void onReadBody(error_code ec, std::size_t) {
    if (read_timed_out_) return onTimedOut();
    if (ec) return onReadError(ec);
    onRequest();
  }

  void stopReading() {
    reading_ = false;
    read_timer_.cancel();
  }

  void onTimedOut() {
    stopReading();
    if (!receivedSome()) return closeNow();  // idle keep-alive connection: nothing to answer
    bump(s_.metrics.rejected_408);
    sendFinal(problem(11, http::status::request_timeout, "request not received in time"));
  }

  void onReadError(error_code ec) {
    stopReading();
    if (ec == http::error::body_limit) {
      bump(s_.metrics.rejected_413);
      return sendFinal(problem(11, http::status::payload_too_large,
                               "request body exceeds " + std::to_string(s_.options.max_body_bytes) + " bytes"));
    }
    if (ec == http::error::header_limit) {
      bump(s_.metrics.rejected_431);
      return sendFinal(problem(11, http::status::request_header_fields_too_large,
                               "request header exceeds " + std::to_string(s_.options.max_header_bytes) + " bytes"));
    }
    if (!isDisconnect(ec) && isHttpParseError(ec)) {
      bump(s_.metrics.rejected_400);
      return sendFinal(problem(11, http::status::bad_request, "malformed HTTP request: " + ec.message()));
    }
    closeNow();
  }

  void onRequest() {
    stopReading();
    bump(s_.metrics.total_requests);
    ++served_;
    Request req = parser_->release();
    parser_.reset();
    if (s_.ws && websocket::is_upgrade(req)) return onUpgradeRequest(std::move(req));

    const bool head = req.method() == http::verb::head;
    const bool keep_alive = req.keep_alive();
    const unsigned version = req.version();
    const std::string& live = s_.options.liveness_path;
    if (!live.empty() && ssv(req.target()) == live && (head || req.method() == http::verb::get)) {
      // On this strand, whatever the workers are doing (ServerOptions::liveness_path).
      Response res = makeTextResponse(req, http::status::ok, "ok\n");
      res.set(http::field::cache_control, "no-store");
      return onResponse(std::move(res), head, keep_alive);
    }
    net::post(*s_.pool, [self = shared_from_this(), req = std::move(req), head, keep_alive, version]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      HttpResponse res;
      try {
        res = self->s_.http(std::move(req));
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        res = problem(version, http::status::internal_server_error, "internal server error");
      }
      net::post(self->stream_.get_executor(), [self, res = std::move(res), head, keep_alive]() mutable {
        self->onResponse(std::move(res), head, keep_alive);
      });
    });
  }

  void onResponse(HttpResponse res, bool head, bool request_keep_alive) {
    bool keep = false;
    std::visit(
        [&](auto& r) {
          keep = request_keep_alive && r.keep_alive() && !shutting_down_ && !s_.isStopping();
          r.keep_alive(keep);
          if (r.find(http::field::content_length) == r.end() && r.find(http::field::transfer_encoding) == r.end())
            r.prepare_payload();
        },
        res);
    if (head) {  // same header, no body (Content-Length stays that of the GET)
      if (auto* file = std::get_if<FileResponse>(&res)) {
        Response bare{std::move(file->base())};
        res = std::move(bare);
      } else {
        std::get<Response>(res).body().clear();
      }
    }
    if (auto* r = std::get_if<Response>(&res))
      res_.emplace<Response>(std::move(*r));
    else
      res_.emplace<FileResponse>(std::move(std::get<FileResponse>(res)));
    doWrite(keep);
  }

  void onUpgradeRequest(Request req) {
    const auto& origins = s_.options.allowed_origins;
    if (!origins.empty()) {
      auto it = req.find(http::field::origin);
      if (it != req.end()) {
        const std::string_view origin = ssv(it->value());
        if (std::none_of(origins.begin(), origins.end(), [&](const std::string& o) { return iequals(o, origin); })) {
          bump(s_.metrics.rejected_403);
          return sendFinal(problem(req.version(), http::status::forbidden, "origin not allowed"));
        }
      }
    }
    auto shared_req = std::make_shared<Request>(std::move(req));
    net::post(*s_.pool, [self = shared_from_this(), shared_req]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      UpgradeDecision decision;
      try {
        decision = self->s_.ws->onUpgrade(*shared_req);
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        decision = UpgradeDecision::reject(http::status::internal_server_error, "internal server error\n");
      }
      net::post(self->stream_.get_executor(), [self, shared_req, decision = std::move(decision)]() mutable {
        self->onUpgradeDecision(std::move(*shared_req), std::move(decision));
      });
    });
  }

  void onUpgradeDecision(Request req, UpgradeDecision decision) {
    if (shutting_down_ || s_.isStopping()) {
      bump(s_.metrics.rejected_503);
      return sendFinal(problem(req.version(), http::status::service_unavailable, "server shutting down"));
    }
    if (!decision.accepted()) {
      Response res = makeTextResponse(req, decision.status, std::move(decision.body));
      res.keep_alive(false);
      return sendFinal(std::move(res));
    }
    if (!decision.subprotocol.empty()) {
      const auto offered = offeredSubprotocols(req);
      if (std::find(offered.begin(), offered.end(), decision.subprotocol) == offered.end()) {
        bump(s_.metrics.handler_errors);  // the application chose a subprotocol the client did not offer
        return sendFinal(problem(req.version(), http::status::internal_server_error, "internal server error"));
      }
    }
    // The global outbound budget nearly spent: no new subscribers until the readers catch up.
    const std::size_t budget = s_.options.ws_total_queue_bytes;
    if (budget != 0 && s_.metrics.ws_queued_bytes.load() > budget / 4 * 3) {
      bump(s_.metrics.rejected_503);
      Response res = problem(req.version(), http::status::service_unavailable,
                             "the server's outbound WebSocket buffers are nearly full; try again shortly");
      res.set(http::field::retry_after, "5");
      return sendFinal(std::move(res));
    }
    const std::string client = clientAddress(req);
    if (!s_.acquireAddress(client, true, s_.options.max_websockets_per_address)) {
      bump(s_.metrics.rejected_429);
      Response res = problem(req.version(), http::status::too_many_requests, "too many WebSockets from this address");
      res.set(http::field::retry_after, "5");
      return sendFinal(std::move(res));
    }
    WebSocketAddressSlot address_slot(s_, client);
    read_timer_.cancel();
    // The WebSocket session takes the socket (and the connection slot); this session ends here.
    std::make_shared<WebSocketSession>(s_, stream_.release_socket(), std::move(slot_), std::move(address_slot),
                                       std::move(req), std::move(decision.subprotocol), remote_)
        ->run();
  }

  /// The client's address: the peer's, or for a trusted proxy the last X-Forwarded-For entry it
  /// added (the one address in that header the proxy vouches for).
  std::string clientAddress(const Request& req) const {
    const std::string peer = remote_.address().to_string();
    if (!s_.isTrustedProxy(remote_.address())) return peer;
    std::string_view xff = ssv(req["X-Forwarded-For"]);
    if (const size_t comma = xff.rfind(','); comma != std::string_view::npos) xff = xff.substr(comma + 1);
    while (!xff.empty() && xff.front() == ' ') xff.remove_prefix(1);
    while (!xff.empty() && xff.back() == ' ') xff.remove_suffix(1);
    error_code ec;
    const net::ip::address a = net::ip::make_address(std::string(xff), ec);
    return ec ? peer : a.to_string();
  }

  /// Writes a last response, then closes gracefully.
  void sendFinal(Response res) {
    res.keep_alive(false);
    res_.emplace<Response>(std::move(res));
    doWrite(false);
  }

  void doWrite(bool keep_alive) {
    stream_.expires_after(s_.options.write_timeout);
    std::visit(
        [&](auto& r) {
          using T = std::decay_t<decltype(r)>;
          if constexpr (!std::is_same_v<T, std::monostate>) {
            http::async_write(stream_, r,
                              beast::bind_front_handler(&HttpSession::onWrite, shared_from_this(), keep_alive));
          }
        },
        res_);
  }

  void onWrite(bool keep_alive, error_code ec, std::size_t) {
    res_.emplace<std::monostate>();
    if (ec) return closeNow();
    if (!keep_alive) return lingerAndClose();
    doRead();
  }

  /// Half-closes, then discards what the client still sends (at most linger_timeout) so that
  /// closing with unread input does not reset the connection before the client read our answer.
  void lingerAndClose() {
    error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    if (ec) return closeNow();
    stream_.expires_after(s_.options.linger_timeout);
    doLinger();
  }
  void doLinger() {
    stream_.async_read_some(net::buffer(linger_buffer_), [self = shared_from_this()](error_code ec, std::size_t) {
      if (ec) return self->closeNow();
      self->doLinger();
    });
  }

  void closeNow() {
    reading_ = false;
    read_timer_.cancel();
    error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ec);
    stream_.socket().close(ec);
  }

  Server::Impl& s_;
  ConnectionSlot slot_;
  std::uint64_t id_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  net::steady_timer read_timer_;
  std::variant<std::monostate, Response, FileResponse> res_;  // the response being written
  std::array<char, 4096> linger_buffer_{};
  tcp::endpoint remote_;
  bool overloaded_;
  bool over_address_limit_;
  std::uint64_t served_ = 0;  // requests read on this connection
  bool reading_ = false;
  bool read_timed_out_ = false;
  bool shutting_down_ = false;
};

//------------------------------------------------------------------------------------------------
// Listener

class Listener : public std::enable_shared_from_this<Listener> {
 public:
  explicit Listener(Server::Impl& server)
      : s_(server), acceptor_(net::make_strand(server.ioc)), retry_(acceptor_.get_executor()) {}

  Status open(const tcp::endpoint& endpoint, const std::string& where) {
    error_code ec;
    auto fail = [&](const char* what) { return ioError("cannot listen on " + where + ": " + what + ": " + ec.message()); };
    acceptor_.open(endpoint.protocol(), ec);
    if (ec) return fail("open");
    acceptor_.set_option(net::socket_base::reuse_address(true), ec);
    if (ec) return fail("set_option");
    acceptor_.bind(endpoint, ec);
    if (ec) return fail("bind");
    acceptor_.listen(net::socket_base::max_listen_connections, ec);
    if (ec) return fail("listen");
    return Status::ok();
  }
  tcp::endpoint localEndpoint() const {
    error_code ec;
    return acceptor_.local_endpoint(ec);
  }

  void run() {
    net::dispatch(acceptor_.get_executor(), beast::bind_front_handler(&Listener::doAccept, shared_from_this()));
  }
  void stop() {
    net::post(acceptor_.get_executor(), [self = shared_from_this()] {
      error_code ec;
      self->acceptor_.close(ec);
      self->retry_.cancel();
    });
  }

 private:
  void doAccept() {
    // Each connection gets its own strand.
    acceptor_.async_accept(net::make_strand(s_.ioc),
                           beast::bind_front_handler(&Listener::onAccept, shared_from_this()));
  }

  void onAccept(error_code ec, tcp::socket socket) {
    if (!acceptor_.is_open() || ec == net::error::operation_aborted) return;
    if (ec) {  // e.g. out of file descriptors: back off instead of spinning
      retry_.expires_after(std::chrono::milliseconds(50));
      retry_.async_wait([self = shared_from_this()](error_code e) {
        if (!e) self->doAccept();
      });
      return;
    }
    bump(s_.metrics.total_connections);
    // Small messages (acks, state, frame summaries) go out at once: with Nagle's algorithm a write
    // behind an unacknowledged one waits for the peer's delayed ACK (40 ms on Linux).
    error_code nodelay_ec;
    socket.set_option(tcp::no_delay(true), nodelay_ec);
    const std::size_t limit = s_.options.max_connections;
    const bool overloaded = limit != 0 && s_.metrics.open_connections.load() >= limit;
    // Per client address (the balancer's own connections are many clients: not counted).
    error_code remote_ec;
    const tcp::endpoint remote = socket.remote_endpoint(remote_ec);
    std::string address;
    bool over_address_limit = false;
    if (!remote_ec && !s_.isTrustedProxy(remote.address())) {
      address = remote.address().to_string();
      if (!s_.acquireAddress(address, false, s_.options.max_connections_per_address)) {
        over_address_limit = true;
        address.clear();  // not counted, so not released
      }
    }
    std::make_shared<HttpSession>(s_, std::move(socket), overloaded, std::move(address), over_address_limit)->run();
    doAccept();
  }

  Server::Impl& s_;
  tcp::acceptor acceptor_;
  net::steady_timer retry_;
};

}  // namespace

//------------------------------------------------------------------------------------------------
// Server

Status Server::Impl::start() {
  std::lock_guard lock(lifecycle_mutex);
  if (state != State::kNew) return failedPrecondition("server already started (a Server is single use)");
  if (options.io_threads < 1 || options.worker_threads < 1)
    return invalidArgument("io_threads and worker_threads must be >= 1");
  if (!http) return invalidArgument("an HTTP handler is required");
  const std::string where = options.host + ":" + std::to_string(options.port);

  error_code ec;
  tcp::endpoint ep;
  const net::ip::address address = net::ip::make_address(options.host, ec);
  if (!ec) {
    ep = tcp::endpoint(address, options.port);
  } else {
    tcp::resolver resolver(ioc);
    auto results = resolver.resolve(options.host, std::to_string(options.port), ec);
    if (ec || results.empty())
      return invalidArgument("cannot resolve host '" + options.host + "': " + (ec ? ec.message() : "no address"));
    ep = results.begin()->endpoint();
  }

  trusted_proxies.clear();
  for (const std::string& t : options.trusted_proxies) {
    error_code pec;
    const net::ip::address a = net::ip::make_address(t, pec);
    if (pec) return invalidArgument("trusted proxy '" + t + "' is not an IP address");
    trusted_proxies.push_back(a);
  }

  listener = std::make_shared<Listener>(*this);
  FLEXI_RETURN_IF_ERROR(listener->open(ep, where));
  endpoint = listener->localEndpoint();

  pool = std::make_unique<net::thread_pool>(static_cast<std::size_t>(options.worker_threads));
  work.emplace(net::make_work_guard(ioc));
  listener->run();
  for (int i = 0; i < options.io_threads; ++i) io_threads.emplace_back([this] { ioc.run(); });
  state = State::kRunning;
  return Status::ok();
}

void Server::Impl::stop() {
  std::lock_guard lock(lifecycle_mutex);
  if (state != State::kRunning) {
    state = State::kStopped;
    std::lock_guard l(mutex);
    stop_requested = true;
    cv.notify_all();
    return;
  }
  FLEXI_ASSERT(!ioc.get_executor().running_in_this_thread() && !pool->get_executor().running_in_this_thread(),
               "Server::stop() called on one of the server's own threads (use requestStop())");
  stopping_flag.store(true, std::memory_order_release);
  {
    std::lock_guard l(mutex);
    stopping = true;
    stop_requested = true;
    cv.notify_all();
  }
  listener->stop();
  for (auto& s : liveSessions()) s->beginShutdown();
  if (!waitForNoSessions(options.drain_timeout)) {
    for (auto& s : liveSessions()) s->forceClose();
    waitForNoSessions(std::chrono::milliseconds(1000));
  }
  work.reset();
  ioc.stop();
  for (auto& t : io_threads) t.join();
  io_threads.clear();
  pool->join();  // every handler task posted so far runs to completion (onClose included)
  state = State::kStopped;
}

Server::Server(ServerOptions options, HttpHandler http, std::shared_ptr<WebSocketHandler> ws)
    : impl_(std::make_unique<Impl>(std::move(options), std::move(http), std::move(ws))) {}

Server::~Server() { stop(); }

Status Server::start() { return impl_->start(); }

std::uint16_t Server::port() const { return impl_->endpoint.port(); }

tcp::endpoint Server::localEndpoint() const { return impl_->endpoint; }

void Server::stop() { impl_->stop(); }

void Server::requestStop() {
  std::lock_guard l(impl_->mutex);
  impl_->stop_requested = true;
  impl_->cv.notify_all();
}

void Server::stopOnSignals() {
  std::lock_guard lock(impl_->lifecycle_mutex);
  if (impl_->state != Impl::State::kRunning || impl_->signals) return;
  impl_->signals = std::make_unique<net::signal_set>(impl_->ioc, SIGINT, SIGTERM);
  impl_->signals->async_wait([this](error_code ec, int) {
    if (!ec) requestStop();
  });
}

void Server::wait() {
  std::unique_lock l(impl_->mutex);
  impl_->cv.wait(l, [&] { return impl_->stop_requested; });
}

TransportMetricsSnapshot Server::metrics() const { return impl_->metrics.snapshot(); }

}  // namespace flexi::server
