// 32 concurrent clients (16 status, 16 watch) while one teacher streams audio,
// in realtime mode (issue 5, item 2). Asserts that every request is answered,
// that watchers see every tick in order, and that a watcher that stops reading
// is cut off. Deadline misses and step/lateness figures are REPORTED (printed
// and recorded as test properties), not asserted: the machine is shared.
#include <gtest/gtest.h>
#include <sys/socket.h>

#include <atomic>
#include <cstdio>
#include <thread>
#include <vector>

#include "client/connection.h"
#include "tests/integration/daemon_harness.h"

namespace sail::testing {
namespace {

using client::Connection;
using nlohmann::json;

TEST(ConcurrencyTest, ThirtyTwoClientsWhileATeacherStreams) {
  // The buffer must hold a burst of events for a *reading* watcher: the
  // daemon counts a frame as unsent until its write's completion handler
  // runs, so after the I/O thread was kept from running (a loaded machine,
  // ASan) every watcher briefly holds several ticks of events, and 16 reading
  // clients under ASan on 2 cores can fall behind for a while. The daemon's
  // default, 256 KiB, is ~8 s of events (64 KiB, ~2 s, cut off all 16 reading
  // watchers in a CI run at lateness max 178 ms); the watcher that never reads
  // still passes it once its kernel buffers are full, which the test waits for
  // without a time limit.
  Daemon d("realtime", {"--watch-buffer", "262144"});
  ASSERT_TRUE(d.ok()) << d.log();
  const std::string corpus = d.dir() + "/corpus";
  ASSERT_EQ(Sailctl(d.socket(), {"corpus", "synth", "--out", corpus, "--speakers", "2", "--reps", "2", "--words",
                                 "one,two", "--seed", "3"})
                .exit_code,
            0);

  // A watcher that never reads, with a tiny receive buffer.
  auto slow = Connection::Open(d.socket());
  ASSERT_TRUE(slow.ok());
  int tiny = 1024;
  ::setsockopt((*slow)->fd(), SOL_SOCKET, SO_RCVBUF, &tiny, sizeof tiny);
  ASSERT_TRUE((*slow)->Send("watch", json::object()).ok());

  std::atomic<bool> teaching{true};
  std::atomic<int> status_ok{0}, status_failed{0}, watch_failed{0}, watch_gaps{0};
  std::atomic<long> events{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < 16; ++i) {
    clients.emplace_back([&] {
      auto c = Connection::Open(d.socket());
      if (!c.ok()) {
        ++status_failed;
        return;
      }
      while (teaching.load()) {
        auto r = (*c)->Call("status");
        if (r.ok() && r->ok && r->result.contains("tick")) {
          ++status_ok;
        } else {
          ++status_failed;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    });
    clients.emplace_back([&] {
      auto c = Connection::Open(d.socket());
      if (!c.ok() || !(*c)->Call("watch").ok()) {
        ++watch_failed;
        return;
      }
      int64_t prev = -1;
      while (teaching.load()) {
        auto e = (*c)->Receive();
        if (!e.ok()) {
          ++watch_failed;
          return;
        }
        if (!e->is_event) continue;
        const int64_t t = e->result["tick"].get<int64_t>();
        if (prev >= 0 && t != prev + 1) ++watch_gaps;
        prev = t;
        ++events;
      }
    });
  }

  // The teacher: utterances and imposed actions, in real time.
  const json before = Status(d.socket());
  int said = 0;
  for (int round = 0; round < 2; ++round) {
    for (const char* f : {"one_s01_0", "two_s01_0", "one_s02_1", "two_s02_1"}) {
      const RunResult r = Sailctl(d.socket(), {"say", corpus + "/" + f + ".wav"});
      EXPECT_EQ(r.exit_code, 0) << r.err;
      said += r.exit_code == 0;
      EXPECT_EQ(Sailctl(d.socket(), {"impose", f[0] == 'o' ? "1" : "2", "--ticks", "10"}).exit_code, 0);
      EXPECT_EQ(Sailctl(d.socket(), {"silence", "0.3"}).exit_code, 0);
    }
  }
  // Wait until the stalled watcher has been cut off (the daemon decides when
  // its buffers are full; no wall-clock limit here).
  json s = Status(d.socket());
  while (s.value("watch_cut_offs", 0) < 1) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    s = Status(d.socket());
  }
  teaching = false;
  for (auto& t : clients) t.join();
  const json after = Status(d.socket());

  EXPECT_EQ(said, 8);
  EXPECT_GT(status_ok.load(), 16);
  EXPECT_EQ(status_failed.load(), 0);
  EXPECT_EQ(watch_failed.load(), 0) << "a reading watcher must not be cut off";
  EXPECT_EQ(watch_gaps.load(), 0) << "watchers see every tick, in order";
  EXPECT_GE(after.value("watch_cut_offs", 0), 1);
  EXPECT_GT(after["tick"].get<uint64_t>(), before["tick"].get<uint64_t>());

  const auto& rt = after["realtime"];
  std::printf(
      "32 clients + teacher, realtime: ticks %s, status answered %d, watch events %ld, deadline_misses %s, "
      "step_us p50 %s p99 %s max %s, lateness_us p50 %s p99 %s max %s, drift_ticks %.3f, cut_offs %s\n",
      after["tick"].dump().c_str(), status_ok.load(), events.load(), after["deadline_misses"].dump().c_str(),
      after["step_us"]["p50"].dump().c_str(), after["step_us"]["p99"].dump().c_str(),
      after["step_us"]["max"].dump().c_str(), rt["lateness_us"]["p50"].dump().c_str(),
      rt["lateness_us"]["p99"].dump().c_str(), rt["lateness_us"]["max"].dump().c_str(),
      rt["drift_ticks"].get<double>(), after["watch_cut_offs"].dump().c_str());
  RecordProperty("deadline_misses", after["deadline_misses"].dump());
  RecordProperty("step_us_p99", after["step_us"]["p99"].dump());
  RecordProperty("lateness_us_max", rt["lateness_us"]["max"].dump());
  RecordProperty("drift_ticks", rt["drift_ticks"].dump());
  EXPECT_EQ(d.Terminate(), 0) << d.log();
}

}  // namespace
}  // namespace sail::testing
