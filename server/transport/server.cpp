// The server's lifecycle (server/transport/server.h): start (resolve, listen, worker pool, I/O
// threads), the listener that accepts connections and counts them per address, graceful stop,
// signals, and the transport's metrics. The sessions are in http_session.cpp and
// websocket_session.cpp; what they share in server_impl.h.
#include "server/transport/server_impl.h"

namespace flexi::server {

TransportMetricsSnapshot TransportMetrics::snapshot() const {
  TransportMetricsSnapshot s;
  s.open_connections = open_connections.load(std::memory_order_relaxed);
  s.open_websockets = open_websockets.load(std::memory_order_relaxed);
  s.total_connections = total_connections.load(std::memory_order_relaxed);
  s.total_requests = total_requests.load(std::memory_order_relaxed);
  s.total_websockets = total_websockets.load(std::memory_order_relaxed);
  s.ws_messages_in = ws_messages_in.load(std::memory_order_relaxed);
  s.ws_messages_out = ws_messages_out.load(std::memory_order_relaxed);
  s.ws_messages_replaced = ws_messages_replaced.load(std::memory_order_relaxed);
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


namespace detail {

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
    startHttpSession(s_, std::move(socket), overloaded, std::move(address), over_address_limit);
    doAccept();
  }

  Server::Impl& s_;
  tcp::acceptor acceptor_;
  net::steady_timer retry_;
};


}  // namespace detail

using detail::Listener;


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
