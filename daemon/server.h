// Server: the listening sockets and the set of sessions, on one io_context
// thread. The Unix socket is created with mode 0600 (umask'd from birth, then
// chmod'ed) and only inside a directory no other user can enter; loopback TCP
// is opened only when asked for, and its sessions must authenticate with the
// token (compared in constant time) before anything else.
//
// It also fans the tick loop's telemetry out to watchers: the tick thread only
// posts a wake-up (coalesced: at most one pending), and the I/O thread copies
// the new records from the ring, encodes each once and queues it on every
// watcher; a watcher that stops reading is cut off (Session::SendEvent), so no
// client can slow the tick loop or the other clients.
//
// Thread-safety: all methods on the I/O thread, except NotifyTick() (any thread).
#ifndef SAIL_DAEMON_SERVER_H_
#define SAIL_DAEMON_SERVER_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include <utility>  // before asio: Boost 1.74's awaitable.hpp needs std::exchange

#include <boost/asio.hpp>

#include "daemon/tick_loop.h"
#include "protocol/message.h"
#include "util/status.h"

namespace sail::daemon {

class Session;

struct ServerOptions {
  std::string socket_path;
  std::optional<uint16_t> tcp_port;  // loopback only
  std::string tcp_host = "127.0.0.1";
  std::string token;                 // REQUIRED non-empty when tcp_port is set
  std::chrono::milliseconds idle_timeout{300'000};
  size_t max_in_flight = 64;
  size_t watch_buffer_bytes = 256 * 1024;
  size_t max_output_bytes = 96u * 1024 * 1024;
  std::string version = "0.1.0";
};

class Server {
 public:
  Server(boost::asio::io_context& io, TickLoop& loop, ServerOptions options);
  ~Server();

  // Binds the Unix socket (and TCP if asked) and starts accepting.
  // Errors: kFailedPrecondition (socket dir accessible by others, another
  // saild listening), kIOError (bind/listen failed), kInvalidArgument.
  Status Listen();
  // Stops accepting, closes every session, removes the socket file.
  void CloseAll();

  // Tick thread -> I/O thread wake-up for the watch fan-out.
  void NotifyTick();

  // For sessions and handlers (I/O thread).
  boost::asio::io_context& io() noexcept { return io_; }
  TickLoop& loop() noexcept { return loop_; }
  boost::asio::thread_pool& background() noexcept { return background_; }
  const ServerOptions& options() const noexcept { return options_; }
  const protocol::Greeting& greeting() const noexcept { return greeting_; }
  void Remove(Session* s);
  size_t session_count() const noexcept { return sessions_.size(); }
  size_t watcher_count() const;
  void CountCutOff() noexcept { ++cut_offs_; }
  uint64_t cut_offs() const noexcept { return cut_offs_; }
  uint64_t sessions_accepted() const noexcept { return next_id_ - 1; }
  bool TokenMatches(std::string_view presented) const noexcept;

 private:
  void AcceptUnix();
  void AcceptTcp();
  void Adopt(boost::asio::generic::stream_protocol::socket s, bool tcp, std::string peer);
  void FanOut();

  boost::asio::io_context& io_;
  TickLoop& loop_;
  ServerOptions options_;
  protocol::Greeting greeting_;
  boost::asio::thread_pool background_{1};  // plot/arm drawing (MPD's BackgroundCommand)
  std::optional<boost::asio::local::stream_protocol::acceptor> unix_;
  std::optional<boost::asio::ip::tcp::acceptor> tcp_;
  std::map<uint64_t, std::shared_ptr<Session>> sessions_;  // ordered: deterministic fan-out
  uint64_t next_id_ = 1;
  uint64_t fanout_seq_ = 0;
  std::atomic<bool> fanout_pending_{false};
  uint64_t cut_offs_ = 0;
  bool socket_created_ = false;
};

// Constant-time comparison (no early exit on the first differing byte; the
// length difference is folded in, and the loop runs over the presented token).
bool ConstantTimeEquals(std::string_view a, std::string_view b) noexcept;

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_SERVER_H_
