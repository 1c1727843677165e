// TelemetryRing: the last N ticks' telemetry, which `watch` streams and `plot`
// and `arm` draw. Written by the tick thread (one Push per tick), read by the
// I/O thread. The lock is held only to copy records, never across I/O, so a
// reader can delay a Push by at most one bounded memcpy (the mutex inherits
// priority, so a reader preempted inside it runs at the tick thread's).
//
// Thread-safety: all methods are thread-safe.
#ifndef SAIL_DAEMON_TELEMETRY_RING_H_
#define SAIL_DAEMON_TELEMETRY_RING_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <vector>

#include "daemon/pi_mutex.h"
#include "engine/agent/agent.h"

namespace sail::daemon {

struct TelemetryRecord {
  uint64_t seq = 0;              // 1, 2, 3 ... (ring position; 0 = none)
  engine::TickTelemetry t;
  std::array<float, 3> joints{};  // the arm after this tick
  float tip_x = 0;
  float tip_y = 0;
  int arm_action = 0;            // what the arm executed
  uint32_t step_us = 0;          // agent tick + arm step
  int64_t lateness_us = 0;       // realtime: start minus scheduled start
};

class TelemetryRing {
 public:
  // REQUIRES: capacity >= 1.
  explicit TelemetryRing(size_t capacity);

  // Appends one record (its seq is assigned here) and returns that seq.
  uint64_t Push(TelemetryRecord r);
  // The seq of the newest record (0 if empty).
  uint64_t latest() const;
  size_t capacity() const noexcept { return cap_; }
  // Records with seq > after, oldest first, at most max_records (the newest
  // ones if more are available). Records already overwritten are skipped.
  std::vector<TelemetryRecord> Since(uint64_t after, size_t max_records) const;
  // The newest n records, oldest first.
  std::vector<TelemetryRecord> Last(size_t n) const;

 private:
  const size_t cap_;
  // Priority inheritance: the SCHED_FIFO tick thread pushes, the normal I/O
  // thread copies; a preempted reader must not hold up a Push.
  mutable PiMutex mu_;
  std::vector<TelemetryRecord> buf_;  // GUARDED_BY(mu_)
  uint64_t next_seq_ = 1;             // GUARDED_BY(mu_)
};

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_TELEMETRY_RING_H_
