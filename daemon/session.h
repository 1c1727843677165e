// Session: one client connection (Unix socket or loopback TCP) on the I/O
// thread. It reads frames (protocol/frame.h) with the request caps, hands each
// request to the command handlers (daemon/handlers.h), and writes replies in
// request order (pipelining is allowed: a reply slot is opened per request and
// the replies leave in slot order, whichever finishes first).
//
// Defences (MPD's client caps):
//  - frame caps: header <= 64 KiB, payload <= 8 MiB, checked on the 8-byte
//    prefix; a framing error gets a bad_frame reply and the connection closes;
//  - at most max_in_flight unanswered requests; beyond that the session stops
//    reading (the kernel's socket buffer then pushes back on the client);
//  - idle timeout: a session with no request outstanding, not watching, that
//    sends nothing (or only part of a frame) for idle_timeout is closed;
//  - output cap: a watcher whose unsent output exceeds watch_buffer_bytes (it
//    stopped reading) is cut off; any session beyond max_output_bytes too.
//
// Thread-safety: every method runs on the I/O thread (the io_context's one
// thread). Completions from the tick loop reach a session through asio::post.
#ifndef SAIL_DAEMON_SESSION_H_
#define SAIL_DAEMON_SESSION_H_

#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>

#include <utility>  // before asio: Boost 1.74's awaitable.hpp needs std::exchange

#include <boost/asio.hpp>

#include "audio/resampler.h"
#include "protocol/frame.h"
#include "protocol/message.h"

namespace sail::daemon {

class Server;

class Session : public std::enable_shared_from_this<Session> {
 public:
  using Socket = boost::asio::generic::stream_protocol::socket;

  Session(Server& server, Socket socket, bool needs_auth, uint64_t id, std::string peer);
  ~Session();

  // Sends the greeting and starts reading.
  void Start();
  // Closes now (pending output is dropped). Idempotent.
  void Close(std::string_view why);
  bool closed() const noexcept { return closed_; }

  // Reply slots: Open one per request, Fill it with the encoded reply frame.
  uint64_t OpenSlot();
  void FillSlot(uint64_t slot, std::string frame);
  // Fills the slot with an error reply; with close=true the session closes
  // once that reply (and everything before it) has been written.
  void FillError(uint64_t slot, std::optional<uint64_t> seq, const protocol::WireError& e,
                 bool close = false);

  // Watch stream. Sends one event frame; cuts the session off if its unsent
  // output exceeds the watch cap (the client stopped reading).
  void SendEvent(const std::string& frame);
  bool watching() const noexcept { return watching_; }
  void set_watching(bool w, uint64_t after_seq) { watching_ = w; watch_seq_ = after_seq; }
  uint64_t watch_seq() const noexcept { return watch_seq_; }
  void set_watch_seq(uint64_t s) noexcept { watch_seq_ = s; }

  bool needs_auth() const noexcept { return needs_auth_ && !authed_; }
  void set_authed() noexcept { authed_ = true; }
  uint64_t id() const noexcept { return id_; }
  const std::string& peer() const noexcept { return peer_; }
  size_t out_bytes() const noexcept { return out_bytes_; }

  // The resampler of an utterance sent in several `say` chunks ("more": true).
  std::unique_ptr<audio::StreamResampler>& say_stream() { return say_stream_; }

 private:
  void DoRead();
  void OnRead(const boost::system::error_code& ec, size_t n);
  void ProcessFrames();
  void Queue(std::string frame);
  void DoWrite();
  void ArmIdleTimer();
  void OnIdle(const boost::system::error_code& ec);

  Server& server_;
  Socket socket_;
  boost::asio::steady_timer idle_timer_;
  const bool needs_auth_;
  bool authed_ = false;
  const uint64_t id_;
  const std::string peer_;
  protocol::FrameDecoder decoder_;
  std::array<char, 64 * 1024> read_buf_{};
  bool reading_ = false;
  bool closed_ = false;
  bool close_after_write_ = false;
  bool stop_processing_ = false;

  // In-order replies: slots [slot_base_, slot_base_ + slots_.size()).
  std::deque<std::optional<std::string>> slots_;
  uint64_t slot_base_ = 0;
  std::optional<uint64_t> close_at_slot_;

  std::deque<std::string> out_;
  size_t out_bytes_ = 0;
  bool writing_ = false;

  bool watching_ = false;
  uint64_t watch_seq_ = 0;
  std::unique_ptr<audio::StreamResampler> say_stream_;
};

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_SESSION_H_
