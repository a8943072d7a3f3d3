#pragma once
// The HTTP/1.1 + WebSocket server on one port (Boost.Beast/Asio), knowing nothing of the
// application: it calls an HttpHandler and a WebSocketHandler (server/transport/handler.h) on a
// worker pool and does everything network-shaped itself: accept, parse with explicit limits,
// timeouts, keep-alive, upgrade with Origin check, bounded outbound queues with one write in flight,
// rate limits, connection limits, metrics and graceful shutdown.
//
// Structure (after Beast's example/websocket/server/chat-multi): a Listener accepts each socket
// onto its own strand; an HttpSession reads requests (header, then body), hands each one to the
// worker pool and writes the answer back on its strand; an upgrade request becomes a
// WebSocketSession that owns the socket from then on. I/O threads never run application code.

#include "core/common/status.h"
#include "server/transport/handler.h"

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace flexi::server {

/// What to do with a WebSocket message beyond the per-connection rate.
enum class RateLimitAction {
  kDrop,   ///< drop it, count it and call WebSocketHandler::onRateLimited (the connection stays)
  kClose,  ///< close the connection with 1008 "rate limit exceeded"
};

struct ServerOptions {
  // --- Listening ---
  /// Address to bind: an IP literal or a resolvable name. Loopback by default: exposing the
  /// server is an explicit choice.
  std::string host = "127.0.0.1";
  /// TCP port; 0 picks an ephemeral one, readable from Server::port() after start().
  std::uint16_t port = 8080;
  /// Threads running the sockets (parse, write, timers). They never run handlers. >= 1.
  int io_threads = 1;
  /// Threads running the application's handlers (HTTP, WebSocket). >= 1.
  int worker_threads = 4;
  /// Nice increment of the worker threads (Linux: per thread; raising it needs no privilege): the
  /// I/O threads' short work (accepting, parsing, writing, /healthz) then runs before the
  /// handlers' long work whenever both want a core. 0 leaves them as they are.
  int worker_nice = 5;
  /// Open TCP connections (HTTP and WebSocket together) beyond which a new connection gets one
  /// 503 Service Unavailable answer and is closed. 0 = unlimited.
  std::size_t max_connections = 1024;
  /// Open TCP connections from one client address beyond which a new one from it gets one 429 Too
  /// Many Requests answer at once (its request is not waited for) and is closed, so that one
  /// client (a slowloris, a runaway script) cannot take the slots others need. 0 = unlimited.
  /// Connections from trusted_proxies are not counted.
  std::size_t max_connections_per_address = 256;
  /// Load balancers / reverse proxies in front of the server (IP literals, e.g. "127.0.0.1",
  /// "::1"). Their connections are exempt from the per-address connection limit (they carry many
  /// clients), and for the per-address WebSocket limit the client is the last address of their
  /// X-Forwarded-For header. Empty: every peer is a client.
  std::vector<std::string> trusted_proxies;

  // --- HTTP ---
  /// Largest request line + header block, bytes; beyond it: 431 and close.
  std::uint32_t max_header_bytes = 16 * 1024;
  /// Largest request body, bytes; beyond it: 413 Payload Too Large (JSON problem body) and close.
  std::uint64_t max_body_bytes = 64ull * 1024 * 1024;
  /// Time allowed to receive a complete request header, counted from when the server starts
  /// waiting for it (so also the keep-alive idle time between requests). A client that sent part
  /// of a header by then gets 408 and is dropped (slowloris); an idle one is closed silently.
  std::chrono::milliseconds header_timeout{10'000};
  /// The same for the first request of a new connection, shorter: a client that connects and then
  /// dawdles over its first request line holds a slot without ever having been served. (The
  /// smaller of the two applies.)
  std::chrono::milliseconds first_header_timeout{3'000};
  /// Time allowed to receive the body once the header is in; beyond it: 408 and close.
  std::chrono::milliseconds body_timeout{60'000};
  /// Time allowed to write one response (or one WebSocket handshake answer); beyond it: drop.
  std::chrono::milliseconds write_timeout{30'000};
  /// After a final response (Connection: close) the server half-closes and discards input for at
  /// most this long before closing, so the client reads the answer instead of a reset.
  std::chrono::milliseconds linger_timeout{1'000};

  // --- WebSocket ---
  /// Origins (exact "scheme://host[:port]", compared case-insensitively) allowed to open a
  /// WebSocket; an upgrade whose Origin header is not listed gets 403 before the application is
  /// asked. Empty = any origin. A request without Origin (not a browser) is allowed: Origin checks
  /// protect browsers from cross-site pages, they do not authenticate other clients.
  std::vector<std::string> allowed_origins;
  /// Largest incoming message, bytes (after reassembly); beyond it: close 1009 "message too big".
  std::size_t max_ws_message_bytes = 16 * 1024 * 1024;
  /// Outbound queue bound per connection, messages and bytes (the message being written counts).
  /// Exceeding either means the client is too slow: close 1008 "client is too slow".
  std::size_t ws_max_queue_messages = 1024;
  std::size_t ws_max_queue_bytes = 64 * 1024 * 1024;
  /// Received messages waiting for their handler, per connection; at this many the server stops
  /// reading that socket until the handler catches up (TCP backpressure instead of a backlog).
  std::size_t ws_max_pending_messages = 64;
  /// Token bucket per connection: sustained messages per second (0 = unlimited) and burst size
  /// (0 = max(1, messages_per_second)).
  double ws_messages_per_second = 0;
  double ws_message_burst = 0;
  RateLimitAction ws_rate_limit_action = RateLimitAction::kDrop;
  /// WebSockets open from one client address (see trusted_proxies) beyond which an upgrade gets
  /// 429 Too Many Requests. 0 = unlimited.
  std::size_t max_websockets_per_address = 128;
  /// Server-wide bound on what all WebSocket outbound queues hold together, bytes and messages: the
  /// memory clients that do not read can take from everyone. When a message would exceed it, the
  /// connection with the largest queue is closed 1008 "client is too slow" (the sender itself when
  /// it is that one), so the budget sheds the slowest readers first. Past three quarters of it, new
  /// upgrades are refused with 503 (Retry-After). 0 = unlimited.
  std::size_t ws_total_queue_bytes = 256 * 1024 * 1024;
  std::size_t ws_total_queue_messages = 65'536;
  /// Opening/closing handshake limit (Beast timeout::handshake_timeout).
  std::chrono::milliseconds ws_handshake_timeout{30'000};
  /// With no data from the client for half of this, the server pings; with none for all of it the
  /// connection is dropped (Beast timeout::idle_timeout with keep_alive_pings). 0 = never.
  std::chrono::milliseconds ws_idle_timeout{60'000};
  /// Once the server decides to close (too slow, stop(), Connection::close, limits), the socket is
  /// torn down if the queue has not drained and the close handshake completed within this (e.g.
  /// a client that never reads).
  std::chrono::milliseconds ws_close_timeout{5'000};

  // --- Liveness ---
  /// A GET/HEAD of exactly this path is answered "ok" by the transport itself on its I/O thread,
  /// never queued behind application handlers: liveness means the process and its event loop are
  /// alive, and it must stay answerable when every worker is busy. Empty: the application gets it.
  std::string liveness_path = "/healthz";

  // --- Shutdown ---
  /// stop(): time allowed for in-flight responses and queued WebSocket messages to be written and
  /// close handshakes to finish before sockets are torn down.
  std::chrono::milliseconds drain_timeout{10'000};
};

/// A consistent-enough copy of the transport counters (each read atomically, not all at once).
struct TransportMetricsSnapshot {
  std::uint64_t open_connections = 0;         ///< TCP connections now open (HTTP + WebSocket)
  std::uint64_t open_websockets = 0;          ///< WebSockets now open
  std::uint64_t total_connections = 0;        ///< connections accepted since start
  std::uint64_t total_requests = 0;           ///< HTTP requests read completely (upgrades included)
  std::uint64_t total_websockets = 0;         ///< WebSocket handshakes completed
  std::uint64_t ws_messages_in = 0;           ///< WebSocket messages received
  std::uint64_t ws_messages_out = 0;          ///< WebSocket messages written
  std::uint64_t ws_messages_replaced = 0;     ///< queued messages replaced by a newer one (Connection::sendLatest)
  std::uint64_t rejected_400 = 0;             ///< malformed requests
  std::uint64_t rejected_403 = 0;             ///< upgrades refused for their Origin
  std::uint64_t rejected_408 = 0;             ///< requests too slow to arrive
  std::uint64_t rejected_413 = 0;             ///< bodies over max_body_bytes
  std::uint64_t rejected_429 = 0;             ///< connections / upgrades over a per-address limit
  std::uint64_t rejected_431 = 0;             ///< headers over max_header_bytes
  std::uint64_t rejected_503 = 0;             ///< connections over max_connections (or during stop)
  std::uint64_t handler_errors = 0;           ///< handlers that threw (500 / close 1011)
  std::uint64_t ws_too_big_closes = 0;        ///< closes 1009 for an oversize message
  std::uint64_t slow_client_closes = 0;       ///< closes 1008 "client is too slow" (budget closes included)
  std::uint64_t budget_closes = 0;            ///< of those, closes to keep ws_total_queue_bytes / _messages
  std::uint64_t ws_queued_bytes = 0;          ///< bytes queued on all WebSockets now (gauge)
  std::uint64_t rate_limited_messages = 0;    ///< messages over the per-connection rate
  std::uint64_t ws_queue_depth_max = 0;       ///< deepest outbound queue seen (messages)
};

/// The live counters; the server owns one. Relaxed atomics: for /metrics, not for synchronisation.
struct TransportMetrics {
  std::atomic<std::uint64_t> open_connections{0}, open_websockets{0}, total_connections{0}, total_requests{0},
      total_websockets{0}, ws_messages_in{0}, ws_messages_out{0}, rejected_400{0}, rejected_403{0}, rejected_408{0},
      rejected_413{0}, rejected_429{0}, rejected_431{0}, rejected_503{0}, handler_errors{0}, ws_too_big_closes{0},
      slow_client_closes{0}, budget_closes{0}, rate_limited_messages{0}, ws_queue_depth_max{0},
      ws_messages_replaced{0};
  /// Bytes and messages in all WebSocket outbound queues now (the global budget's accounts).
  std::atomic<std::uint64_t> ws_queued_bytes{0}, ws_queued_messages{0};

  TransportMetricsSnapshot snapshot() const;
  /// ws_queue_depth_max = max(ws_queue_depth_max, depth).
  void noteQueueDepth(std::uint64_t depth);
};

/// One listening port. Construct, start(), serve until stop() (or a signal, see stopOnSignals()).
/// Single use: after stop() it cannot be started again. Thread-safe: every member may be called
/// from any thread except that stop() and wait() must not run on the server's own I/O or worker
/// threads (a handler wanting to stop the server calls requestStop()).
class Server {
 public:
  /// `ws` may be null: upgrade requests then reach `http` like any other request.
  Server(ServerOptions options, HttpHandler http, std::shared_ptr<WebSocketHandler> ws = nullptr);
  /// Stops (as stop()) if still running.
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Resolves host, binds, listens and starts the I/O and worker threads. Fails with a Status
  /// naming host:port and the cause: invalid options, unresolvable host, address in use,
  /// permission denied; or when called twice.
  Status start();
  /// The bound port (the actual one when options.port was 0); 0 before start().
  std::uint16_t port() const;
  /// The bound endpoint; unspecified before start().
  tcp::endpoint localEndpoint() const;

  /// Graceful shutdown, blocking until done: stops accepting; lets handlers in flight finish and
  /// their responses be written (then Connection: close), closes idle keep-alive connections;
  /// WebSockets send what is queued, then close 1001 "going away" (onClose follows). What is still
  /// open after drain_timeout is torn down. Then joins the I/O threads and waits for every handler
  /// task to return (the worker pool is drained, not abandoned). Idempotent.
  void stop();
  /// Asks for stop() without blocking (safe from handlers and signal callbacks): wakes wait().
  void requestStop();
  /// Makes SIGINT and SIGTERM call requestStop() (through asio::signal_set on the I/O threads).
  /// Call after start(). For `flexistickers serve`: start(); stopOnSignals(); wait(); stop().
  void stopOnSignals();
  /// Blocks until requestStop(), a signal from stopOnSignals() or stop().
  void wait();

  TransportMetricsSnapshot metrics() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace flexi::server
