#pragma once
// Private to server/transport (not installed, not included outside it): what the transport's
// translation units share. Server::Impl (the server's state: options, handlers, metrics, live
// sessions, per-address counts, the outbound budget, the io_context and the worker pool), the
// base of the per-connection sessions, the connection slots, and how one part starts another:
// listener.cpp accepts and starts an HTTP session (http_session.cpp), which may hand its socket to
// a WebSocket session (websocket_session.cpp). The layout follows Beast's chat-multi example
// (listener, http_session, websocket_session, shared state).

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

namespace detail {

inline std::string_view ssv(beast::string_view s) { return {s.data(), s.size()}; }

inline bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

inline void bump(std::atomic<std::uint64_t>& counter) { counter.fetch_add(1, std::memory_order_relaxed); }

/// Lowers the calling worker thread's priority by `nice` the first time it runs a handler
/// (ServerOptions::worker_nice; Linux nice values are per thread). Asio's thread_pool has no
/// thread-start hook, so every task posted to the pool calls this first: one thread_local test.
inline void lowerWorkerPriority(int nice) {
  thread_local bool done = false;
  if (done || nice <= 0) return;
  done = true;
  ::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), nice);
}

/// The transport's own error answers: RFC 9457 problem details, Connection: close.
inline Response problem(unsigned version, http::status status, std::string_view detail) {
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

inline bool isHttpParseError(const error_code& ec) {
  return ec.category() == http::make_error_code(http::error::bad_method).category();
}

/// Client went away or we tore the socket down: nothing to answer.
inline bool isDisconnect(const error_code& ec) {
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


}  // namespace detail

struct Server::Impl {
  ServerOptions options;
  HttpHandler http;
  std::shared_ptr<WebSocketHandler> ws;
  TransportMetrics metrics;

  // Live sessions, for stop(). Guarded by mutex; cv signals "a session went away" and stop requests.
  std::mutex mutex;
  std::condition_variable cv;
  std::unordered_map<std::uint64_t, std::weak_ptr<detail::SessionBase>> sessions;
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
    std::shared_ptr<detail::SessionBase> victim;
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
  std::shared_ptr<detail::Listener> listener;
  std::unique_ptr<net::signal_set> signals;
  std::vector<std::thread> io_threads;

  Impl(ServerOptions o, HttpHandler h, std::shared_ptr<WebSocketHandler> w)
      : options(std::move(o)), http(std::move(h)), ws(std::move(w)), ioc(std::max(1, options.io_threads)) {}

  /// Returns true when stop() has already begun (the session should wind down at once).
  bool registerSession(std::uint64_t id, std::weak_ptr<detail::SessionBase> session) {
    std::lock_guard lock(mutex);
    sessions.emplace(id, std::move(session));
    return stopping;
  }
  void unregisterSession(std::uint64_t id) {
    std::lock_guard lock(mutex);
    sessions.erase(id);
    if (sessions.empty()) cv.notify_all();
  }
  std::vector<std::shared_ptr<detail::SessionBase>> liveSessions() {
    std::lock_guard lock(mutex);
    std::vector<std::shared_ptr<detail::SessionBase>> out;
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

namespace detail {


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

/// Takes over `socket`, an accepted upgrade (its slots move along), and runs the WebSocket.
void startWebSocketSession(Server::Impl& server, tcp::socket&& socket, ConnectionSlot slot,
                           WebSocketAddressSlot address_slot, Request upgrade, std::string subprotocol,
                           tcp::endpoint remote);

/// Runs an HTTP session on an accepted socket. `address` is the client address counted against
/// max_connections_per_address (empty: not counted); `overloaded` / `over_address_limit`: answer
/// 503 / 429 at once.
void startHttpSession(Server::Impl& server, tcp::socket&& socket, bool overloaded, std::string address,
                      bool over_address_limit);

}  // namespace detail
}  // namespace flexi::server
