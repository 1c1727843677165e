#include "daemon/session.h"

#include <spdlog/spdlog.h>

#include "daemon/handlers.h"
#include "daemon/server.h"

namespace sail::daemon {

namespace asio = boost::asio;
using protocol::WireCode;
using protocol::WireError;

Session::Session(Server& server, Socket socket, bool needs_auth, uint64_t id, std::string peer)
    : server_(server),
      socket_(std::move(socket)),
      idle_timer_(socket_.get_executor()),
      needs_auth_(needs_auth),
      id_(id),
      peer_(std::move(peer)) {}

Session::~Session() = default;

void Session::Start() {
  protocol::Greeting g = server_.greeting();
  g.auth_required = needs_auth_;  // TCP sessions must "auth" first
  Queue(protocol::EncodeGreeting(g));
  ArmIdleTimer();
  DoRead();
}

void Session::Close(std::string_view why) {
  if (closed_) return;
  closed_ = true;
  spdlog::debug("session {} ({}) closed: {}", id_, peer_, why);
  boost::system::error_code ignored;
  idle_timer_.cancel();
  socket_.shutdown(Socket::shutdown_both, ignored);
  socket_.close(ignored);
  out_.clear();
  out_bytes_ = 0;
  server_.Remove(this);
}

uint64_t Session::OpenSlot() {
  slots_.emplace_back();
  return slot_base_ + slots_.size() - 1;
}

void Session::FillSlot(uint64_t slot, std::string frame) {
  if (closed_ || slot < slot_base_ || slot >= slot_base_ + slots_.size()) return;
  slots_[static_cast<size_t>(slot - slot_base_)] = std::move(frame);
  const bool was_full = slots_.size() >= server_.options().max_in_flight;
  while (!slots_.empty() && slots_.front().has_value()) {
    Queue(std::move(*slots_.front()));
    slots_.pop_front();
    if (close_at_slot_ && *close_at_slot_ == slot_base_) close_after_write_ = true;
    ++slot_base_;
  }
  if (close_after_write_) {
    stop_processing_ = true;
    if (!writing_ && out_.empty()) Close("closed after error reply");
    return;
  }
  if (was_full && slots_.size() < server_.options().max_in_flight) {
    ProcessFrames();  // frames may be waiting in the decoder
    DoRead();
  }
  if (slots_.empty()) ArmIdleTimer();
}

void Session::FillError(uint64_t slot, std::optional<uint64_t> seq, const WireError& e, bool close) {
  if (close) {
    close_at_slot_ = slot;
    stop_processing_ = true;
  }
  FillSlot(slot, protocol::EncodeError(seq, e));
}

void Session::SendEvent(const std::string& frame) {
  if (closed_) return;
  if (out_bytes_ + frame.size() > server_.options().watch_buffer_bytes) {
    spdlog::info("session {} ({}): watch client is not reading ({} bytes unsent); cut off", id_,
                 peer_, out_bytes_);
    server_.CountCutOff();
    Close("watch client stopped reading");
    return;
  }
  Queue(frame);
}

void Session::DoRead() {
  if (closed_ || reading_ || stop_processing_) return;
  if (slots_.size() >= server_.options().max_in_flight) return;  // back-pressure
  reading_ = true;
  auto self = shared_from_this();
  socket_.async_read_some(asio::buffer(read_buf_),
                          [self](const boost::system::error_code& ec, size_t n) { self->OnRead(ec, n); });
}

void Session::OnRead(const boost::system::error_code& ec, size_t n) {
  reading_ = false;
  if (closed_) return;
  if (ec) {
    Close(decoder_.mid_frame() ? "peer disconnected mid-message" : "peer disconnected");
    return;
  }
  decoder_.Append(read_buf_.data(), n);
  ArmIdleTimer();
  ProcessFrames();
  DoRead();
}

void Session::ProcessFrames() {
  while (!closed_ && !stop_processing_ && slots_.size() < server_.options().max_in_flight) {
    WireError err;
    std::optional<protocol::Frame> frame = decoder_.Next(&err);
    if (!frame) {
      if (decoder_.failed()) {
        const uint64_t slot = OpenSlot();
        FillError(slot, std::nullopt, err, /*close=*/true);
      }
      return;
    }
    std::optional<uint64_t> seq;
    const uint64_t slot = OpenSlot();
    std::optional<protocol::Request> req = protocol::ParseRequest(std::move(*frame), &err, &seq);
    if (!req) {
      FillError(slot, seq, err);
      continue;
    }
    if (needs_auth() && req->spec->name != "auth") {
      FillError(slot, seq,
                {WireCode::kUnauthorized, "this TCP session must start with \"auth\" and the token"},
                /*close=*/true);
      return;
    }
    Dispatch(server_, *this, std::move(*req), slot);
  }
}

void Session::Queue(std::string frame) {
  if (closed_) return;
  out_bytes_ += frame.size();
  out_.push_back(std::move(frame));
  if (out_bytes_ > server_.options().max_output_bytes) {
    Close("output buffer cap exceeded");
    return;
  }
  DoWrite();
}

void Session::DoWrite() {
  if (writing_ || out_.empty() || closed_) return;
  writing_ = true;
  auto self = shared_from_this();
  asio::async_write(socket_, asio::buffer(out_.front()),
                    [self](const boost::system::error_code& ec, size_t) {
                      self->writing_ = false;
                      if (self->closed_) return;
                      if (ec) {
                        self->Close("write failed");
                        return;
                      }
                      self->out_bytes_ -= self->out_.front().size();
                      self->out_.pop_front();
                      if (self->out_.empty() && self->close_after_write_) {
                        self->Close("closed after error reply");
                        return;
                      }
                      self->DoWrite();
                    });
}

void Session::ArmIdleTimer() {
  if (closed_) return;
  idle_timer_.expires_after(server_.options().idle_timeout);
  auto self = weak_from_this();
  idle_timer_.async_wait([self](const boost::system::error_code& ec) {
    if (auto s = self.lock()) s->OnIdle(ec);
  });
}

void Session::OnIdle(const boost::system::error_code& ec) {
  if (ec || closed_) return;  // cancelled or re-armed
  if (writing_) {
    // A write pending for a whole idle period: the peer stopped reading.
    Close("write stalled for the idle timeout");
    return;
  }
  if (!slots_.empty() || watching_) {
    ArmIdleTimer();  // busy, not idle
    return;
  }
  const WireError e{WireCode::kTimeout, decoder_.mid_frame()
                                            ? "incomplete frame: no bytes for the idle timeout; closing"
                                            : "idle timeout; closing"};
  const uint64_t slot = OpenSlot();
  FillError(slot, std::nullopt, e, /*close=*/true);
}

}  // namespace sail::daemon
