// Exact crash recovery (issue 6, item 1) against the real saild: a scripted
// stepped session is run uninterrupted, and again with kill -9 of the daemon
// at >= 50 random moments (mid-request, mid-journal-append, mid-tick, after
// the reply), re-sending with the same --id what was not acknowledged. After
// every restart the daemon's (tick, state_hash) must be that of the
// uninterrupted run after the acknowledged inputs (or after one more, if the
// killed input was journaled but its reply was lost), and at the end equal.
#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "client/connection.h"
#include "tests/integration/daemon_harness.h"
#include "tests/integration/session_point.h"

namespace sail::testing {
namespace {


// ~160 learning inputs: tone utterances, imposed actions, rewards, silences,
// and a frozen stretch; every one with its own --id.
std::vector<Step> Script(int reps) {
  std::vector<Step> s;
  std::mt19937_64 g(42);
  std::normal_distribution<double> noise(0.0, 1.0);
  auto tone = [&](double f, int ticks) {
    const int n = ticks * 200;
    std::string pcm(static_cast<size_t>(n) * 4, '\0');
    for (int i = 0; i < n; ++i) {
      const double t = i / 11025.0;
      const auto v = static_cast<float>(0.3 * std::sin(2 * M_PI * f * t) + 0.002 * noise(g));
      std::memcpy(pcm.data() + static_cast<size_t>(i) * 4, &v, 4);
    }
    return Step{"say", {{"rate", 11025}, {"channels", 1}, {"format", "f32"}, {"frames", n}}, pcm};
  };
  for (int r = 0; r < reps; ++r) {
    const int action = 1 + r % 3;
    s.push_back(tone(r % 2 == 0 ? 440.0 : 880.0, 20 + r % 7));
    s.push_back({"impose", {{"action", action}, {"ticks", 12}}, ""});
    s.push_back({"silence", {{"seconds", 0.3}}, ""});
    if (r % 3 == 0) s.push_back({"reward", {{"value", r % 2 == 0 ? 1 : -1}}, ""});
    if (r % 36 == 20) s.push_back({"freeze", nlohmann::json::object(), ""});
    if (r % 36 == 25) s.push_back({"unfreeze", nlohmann::json::object(), ""});
    s.push_back({"silence", {{"seconds", 0.2 + 0.01 * r}}, ""});
  }
  for (size_t i = 0; i < s.size(); ++i) s[i].args["id"] = "crash-step-" + std::to_string(i);
  return s;
}




// SAIL_CRASH_KILLS (default 60) sets the number of kills; the script grows
// with it (bench/storage/crash_bench.sh runs 1000).
int WantKills() {
  const char* k = std::getenv("SAIL_CRASH_KILLS");
  const int n = k != nullptr ? std::atoi(k) : 0;
  return n > 0 ? n : 60;
}

TEST(CrashRecoveryTest, KillNineAtFiftyRandomMomentsRecoversExactly) {
  const int want_kills = WantKills();
  const std::vector<Step> script = Script(std::max(36, want_kills * 2 / 5));
  ASSERT_GE(script.size(), 150u);
  const std::string dir = MakeTempDir();

  // 1. Uninterrupted: the reference point after every acknowledged input.
  std::vector<Point> ref;
  {
    SaildProcess d(dir + "/ref");
    ASSERT_TRUE(d.Start());
    auto c = client::Connection::Open(d.socket());
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    ref.push_back(At(*c.value()));
    for (const Step& s : script) {
      auto r = c.value()->Call(s.cmd, s.args, s.payload);
      ASSERT_TRUE(r.ok() && r.value().ok) << s.cmd;
      ref.push_back(At(*c.value()));
    }
    EXPECT_EQ(d.Terminate(), 0);
  }
  ASSERT_GT(ref.back().tick, 2000u);

  // 2. The same session, killed at random moments, while snapshots are
  // taken (on a timer, and on request right before some kills, so that kills
  // land mid-capture and mid-commit too), retained (--keep 3) and the journal
  // is compacted (small segments). Restarts recover head + journal tail.
  SaildProcess d(dir + "/crash", {"--snapshot-every", "0.25", "--keep", "3", "--journal-segment-bytes", "65536"});
  std::mt19937_64 g(20261212);
  size_t acked = 0;  // inputs acknowledged so far
  int kills = 0, duplicates = 0, lost_replies_applied = 0;
  const int kWantKills = want_kills;
  int snapshot_requests = 0, snapshots_acked = 0;
  while (acked < script.size()) {
    ASSERT_TRUE(d.Start()) << "saild did not start after kill " << kills;
    auto c = client::Connection::Open(d.socket());
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    // After a restart the state is the reference after `acked` inputs, or
    // after acked + 1 if the killed one was journaled but not acknowledged.
    const Point p = At(*c.value());
    const bool at_acked = p == ref[acked];
    const bool one_more = acked + 1 < ref.size() && p == ref[acked + 1];
    ASSERT_TRUE(at_acked || one_more) << "after kill " << kills << ": " << p << ", expected "
                                      << ref[acked] << " or " << ref[acked + 1];
    if (one_more) ++lost_replies_applied;
    // Run a few inputs normally (re-sending the unacknowledged one first),
    // then kill while the next is in flight, after a random delay.
    const bool kill_this_round = kills < kWantKills;
    const size_t calm = kill_this_round ? static_cast<size_t>(g() % 3) : script.size();
    for (size_t n = 0; n < calm && acked < script.size(); ++n) {
      auto r = c.value()->Call(script[acked].cmd, script[acked].args, script[acked].payload);
      ASSERT_TRUE(r.ok() && r.value().ok) << "step " << acked;
      if (r.value().result.value("duplicate", false)) ++duplicates;
      ++acked;
      ASSERT_EQ(At(*c.value()), ref[acked]) << "step " << acked;
      if (kill_this_round && g() % 3 == 0) {
        // A committed snapshot: later restarts start from it.
        auto sr = c.value()->Call("snapshot.create", {{"label", "calm-" + std::to_string(acked)}});
        ASSERT_TRUE(sr.ok() && sr.value().ok) << "snapshot after step " << acked;
        ++snapshots_acked;
      }
    }
    if (!kill_this_round || acked >= script.size()) break;
    // Some rounds also ask for a snapshot right before the input (replies
    // come in request order), so the kill may land mid-capture or mid-commit.
    const bool snap = g() % 4 == 0;
    const auto delay = std::chrono::microseconds(g() % 4000);
    std::thread killer([&] {
      std::this_thread::sleep_for(delay);
      ::kill(d.pid(), SIGKILL);
    });
    if (snap) {
      (void)c.value()->Send("snapshot.create", {{"label", "crash-" + std::to_string(kills)}});
      ++snapshot_requests;
    }
    StatusOr<protocol::Reply> r = Status::IOError("not sent");
    if (c.value()->Send(script[acked].cmd, script[acked].args, script[acked].payload).ok()) {
      if (snap) (void)c.value()->Receive();
      r = c.value()->Receive();
    }
    killer.join();
    if (r.ok() && r.value().ok) ++acked;  // the reply made it out before the kill
    d.Kill();
    ++kills;
  }
  ASSERT_TRUE(d.pid() > 0 || d.Start());
  auto c = client::Connection::Open(d.socket());
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(At(*c.value()), ref.back());
  EXPECT_EQ(d.Terminate(), 0);
  // And once more after a clean restart.
  ASSERT_TRUE(d.Start());
  auto c2 = client::Connection::Open(d.socket());
  ASSERT_TRUE(c2.ok());
  EXPECT_EQ(At(*c2.value()), ref.back());
  EXPECT_EQ(d.Terminate(), 0);
  EXPECT_GE(kills, std::min(50, want_kills));
  const std::string log = d.log();
  size_t restored = 0;
  for (size_t at = log.find("restored head snapshot"); at != std::string::npos;
       at = log.find("restored head snapshot", at + 1)) {
    ++restored;
  }
  EXPECT_GT(restored, 0u) << "no restart started from a snapshot";
  std::printf("[ info ] %zu inputs, %d kills, %d snapshots acknowledged, %d requested just before a kill, %zu restarts from a head snapshot, %d re-sent "
              "inputs already applied (duplicate), %d restarts one input ahead of the last ack; final tick %llu "
              "state_hash %s\n",
              script.size(), kills, snapshots_acked, snapshot_requests, restored, duplicates, lost_replies_applied,
              static_cast<unsigned long long>(ref.back().tick), ref.back().hash.c_str());
  if (std::getenv("SAIL_KEEP_TEST_DIRS") == nullptr) {
    std::string cmd = "rm -rf '" + dir + "'";
    if (std::system(cmd.c_str()) != 0) {
      // Best effort.
    }
  }
}

}  // namespace
}  // namespace sail::testing
