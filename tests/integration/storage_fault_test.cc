// Storage faults through the real saild (issue 6 items 5 and 6), over its
// real socket, on real files:
//  - with ENOSPC / EIO injected into every write / sync / rename / dir sync /
//    create of the journal and the snapshot store (saild --test-faults, a
//    FaultInjectionEnv reloaded on SIGUSR1), learning inputs are refused with
//    "cannot persist input", snapshots fail with the error, status and watch
//    keep serving and nothing changes; once the fault clears the same inputs
//    (same --id) are applied once and snapshots work; after a kill -9 the
//    restart equals a daemon that never saw a fault;
//  - with every growth of the live trees' files failing (op "grow": a full
//    disk under DIR/live while the journal still has room), the agent refuses
//    the ticks before anything changes and saild consumes nothing: the
//    journaled input waits, status says why, and once there is room it runs,
//    equal to a daemon that never saw the fault, also after a kill -9;
//  - a torn journal tail (a half-written record after the last one, or the
//    last record cut short) is cut off at restart, which then equals the
//    state after the intact records.
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "client/connection.h"
#include "protocol/wire_error.h"
#include "tests/integration/daemon_harness.h"
#include "tests/integration/session_point.h"

namespace sail::testing {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;


std::vector<Step> Script(int n) {
  std::vector<Step> s;
  char id[64];
  for (int r = 0; s.size() < static_cast<size_t>(n); ++r) {
    const int frames = (15 + r % 6) * 200 + 33;  // a partial hop stays buffered
    std::string pcm(static_cast<size_t>(frames) * 4, '\0');
    for (int i = 0; i < frames; ++i) {
      const auto v = static_cast<float>(0.3 * std::sin(2 * M_PI * (350.0 + 90.0 * (r % 5)) * i / 11025.0));
      std::memcpy(pcm.data() + static_cast<size_t>(i) * 4, &v, 4);
    }
    s.push_back({"say", {{"rate", 11025}, {"channels", 1}, {"format", "f32"}, {"frames", frames}}, pcm});
    s.push_back({"impose", {{"action", 1 + r % 3}, {"ticks", 9}}, ""});
    s.push_back({"silence", {{"seconds", 0.2}}, ""});
    s.push_back({"reward", {{"value", r % 2 ? -1 : 1}}, ""});
  }
  s.resize(static_cast<size_t>(n));
  for (size_t i = 0; i < s.size(); ++i) {
    std::snprintf(id, sizeof id, "fault-%zu", i);
    s[i].args["id"] = id;
  }
  return s;
}



// The reference: (tick, state_hash) after each input of a clean daemon.
std::vector<Point> Reference(const std::string& dir, const std::vector<Step>& script) {
  std::vector<Point> ref;
  SaildProcess d(dir);
  EXPECT_TRUE(d.Start());
  auto c = client::Connection::Open(d.socket());
  EXPECT_TRUE(c.ok());
  if (!c.ok()) return ref;
  ref.push_back(At(**c));
  for (const Step& s : script) {
    auto r = (*c)->Call(s.cmd, s.args, s.payload);
    EXPECT_TRUE(r.ok() && r->ok) << s.cmd;
    ref.push_back(At(**c));
  }
  d.Kill();
  return ref;
}

// kill -9, restart (head snapshot + journal tail), and the state is `want`.
// REQUIRES: no connection of the test to d is open.
void ExpectKillRestartAt(SaildProcess& d, const Point& want) {
  d.Kill();
  ASSERT_TRUE(d.Start()) << d.log();
  auto c = client::Connection::Open(d.socket());
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(At(**c), want);
  c.value().reset();
  d.Kill();
}

// Writes the fault file, signals saild and waits until it logged the change.
void SetFaults(SaildProcess& d, const std::string& file, const std::string& faults, int* generation) {
  {
    std::ofstream f(file, std::ios::trunc);
    f << faults << "\n";
  }
  ++*generation;
  ::kill(d.pid(), SIGUSR1);
  for (;;) {
    const std::string log = d.log();
    size_t n = 0;
    for (size_t at = log.find("test faults now:"); at != std::string::npos; at = log.find("test faults now:", at + 1)) {
      ++n;
    }
    if (static_cast<int>(n) >= *generation) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

class StorageFaultTest : public ::testing::Test {
 protected:
  void TearDown() override {
    if (std::getenv("SAIL_KEEP_TEST_DIRS") == nullptr) fs::remove_all(dir_);
  }
  std::string dir_ = MakeTempDir();
};

TEST_F(StorageFaultTest, FaultsRefuseInputsKeepServingAndRecover) {
  const std::vector<Step> script = Script(24);
  const std::vector<Point> ref = Reference(dir_ + "/ref", script);
  ASSERT_EQ(ref.size(), script.size() + 1);
  const std::string faults = dir_ + "/faults.txt";
  SaildProcess d(dir_ + "/mem", {"--test-faults", faults});
  ASSERT_TRUE(d.Start()) << d.log();
  auto c = client::Connection::Open(d.socket());
  ASSERT_TRUE(c.ok());
  client::Connection& conn = **c;
  int generation = 0;
  size_t next = 0;
  auto send = [&](size_t i) { return conn.Call(script[i].cmd, script[i].args, script[i].payload); };
  for (; next < 4; ++next) ASSERT_TRUE(send(next)->ok);
  ASSERT_TRUE(conn.Call("snapshot.create", {{"label", "before"}})->ok);
  const json head_before = conn.Call("status")->result["head"];

  struct Case {
    const char* faults;
    const char* code;
  };
  const Case cases[] = {{"write ENOSPC", "no_space"}, {"sync EIO", "io_error"},     {"write EIO", "io_error"},
                        {"rename EIO", nullptr},      {"syncdir EIO", nullptr},     {"create ENOSPC", nullptr}};
  for (const Case& k : cases) {
    SCOPED_TRACE(k.faults);
    SetFaults(d, faults, k.faults, &generation);
    const Point before = At(conn);
    if (k.code != nullptr) {
      // A learning input cannot be made durable: refused, nothing applied.
      for (int i = 0; i < 2; ++i) {
        auto r = send(next);
        ASSERT_TRUE(r.ok());
        ASSERT_FALSE(r->ok);
        EXPECT_EQ(protocol::WireCodeName(r->error.code), k.code) << r->error.message;
        EXPECT_NE(r->error.message.find("cannot persist input"), std::string::npos) << r->error.message;
      }
      // sailctl says so in one line, non-zero exit.
      RunResult rr = Sailctl(d.socket(), {"silence", "0.5", "--id", "refused-silence"});
      EXPECT_EQ(rr.exit_code, 1);
      EXPECT_NE(rr.err.find("cannot persist input"), std::string::npos) << rr.err;
    }
    // A snapshot cannot be written: the error is reported, the head stays.
    auto sr = conn.Call("snapshot.create", {{"label", "faulty"}});
    ASSERT_TRUE(sr.ok());
    EXPECT_FALSE(sr->ok) << sr->result.dump();
    // status and watch keep serving; nothing changed.
    const json st = conn.Call("status")->result;
    EXPECT_EQ((Point{st["tick"].get<uint64_t>(), st["state_hash"].get<std::string>()}), before);
    EXPECT_EQ(st["head"], head_before);
    EXPECT_FALSE(st["snapshots"]["error"].get<std::string>().empty());
    if (k.code != nullptr) {
      EXPECT_FALSE(st["journal"]["error"].get<std::string>().empty());
    }
    auto w = client::Connection::Open(d.socket());
    ASSERT_TRUE(w.ok());
    auto wr = (*w)->Call("watch");
    ASSERT_TRUE(wr.ok() && wr->ok);
    // The fault clears: the refused input (same --id) is applied once.
    SetFaults(d, faults, "", &generation);
    auto r = send(next);
    ASSERT_TRUE(r.ok() && r->ok) << r->error.message;
    EXPECT_FALSE(r->result.value("duplicate", false));
    ++next;
    EXPECT_EQ(At(conn), ref[next]);
    EXPECT_TRUE(conn.Call("status")->result["journal"]["error"].get<std::string>().empty());
  }
  ASSERT_TRUE(conn.Call("snapshot.create", {{"label", "after"}})->ok);
  for (; next < script.size(); ++next) ASSERT_TRUE(send(next)->ok);
  EXPECT_EQ(At(conn), ref.back());
  // Nothing committed was damaged: verify passes, and a kill -9 + restart
  // (head snapshot + journal tail) equals the daemon that never saw a fault.
  RunResult v = Sailctl(d.socket(), {"snapshot", "verify"});
  EXPECT_EQ(v.exit_code, 0) << v.err;
  c.value().reset();
  ExpectKillRestartAt(d, ref.back());
}

// saild with --test-faults and every growth of its live trees' files failing
// ("grow ENOSPC"); Send() sends a say from a thread of its own, whose reply is
// held while the ticks are refused, and returns the status once saild has
// refused one.
class HeldSay {
 public:
  explicit HeldSay(const std::string& dir) : faults_(dir + "/faults.txt"), d_(dir + "/mem", {"--test-faults", faults_}) {}
  ~HeldSay() {
    // A test that failed before Join: the kill ends the held call.
    if (t_.joinable()) {
      d_.Kill();
      t_.join();
    }
  }
  SaildProcess& saild() { return d_; }
  client::Connection& watcher() { return *w_; }
  bool Start() {
    if (!d_.Start()) return false;
    auto c = client::Connection::Open(d_.socket());
    auto w = client::Connection::Open(d_.socket());
    if (!c.ok() || !w.ok()) return false;
    c_ = std::move(*c);
    w_ = std::move(*w);
    // The first tick already needs the fresh trees' files to grow.
    SetFaults(d_, faults_, "grow ENOSPC", &generation_);
    return true;
  }
  json Send(const Step& say) {
    t_ = std::thread([this, say] {
      auto r = c_->Call(say.cmd, say.args, say.payload);
      if (r.ok() && r->ok) reply_ = r->result;
      ok_ = r.ok() && r->ok;
      replied_ = true;
    });
    json st = w_->Call("status")->result;
    while (st["tick_errors"].get<uint64_t>() == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      st = w_->Call("status")->result;
    }
    return st;
  }
  void ClearFaults() { SetFaults(d_, faults_, "", &generation_); }
  bool replied() const { return replied_; }
  // Waits for the say's reply: whether it was ok, and its result.
  bool Join(json* result) {
    t_.join();
    *result = reply_;
    return ok_;
  }
  client::Connection& conn() { return *c_; }
  void Close() {
    c_.reset();
    w_.reset();
  }

 private:
  std::string faults_;
  SaildProcess d_;
  std::unique_ptr<client::Connection> c_, w_;
  int generation_ = 0;
  std::thread t_;
  std::atomic<bool> ok_{false}, replied_{false};
  json reply_;
};

TEST_F(StorageFaultTest, LiveTreesThatCannotGrowHoldTheTicksAndLoseNothing) {
  const std::vector<Step> script = Script(8);
  const std::vector<Point> ref = Reference(dir_ + "/ref", script);
  ASSERT_EQ(ref.size(), script.size() + 1);
  HeldSay h(dir_);
  ASSERT_TRUE(h.Start()) << h.saild().log();
  const json st = h.Send(script[0]);
  // Journaled (acknowledged as durable), buffered, not run; status and watch serve.
  EXPECT_EQ(st["tick"].get<uint64_t>(), 0u);
  EXPECT_NE(st["tick_error"].get<std::string>().find("NoSpace"), std::string::npos) << st.dump();
  EXPECT_GT(st["buffered_samples"].get<uint64_t>(), 0u);
  EXPECT_EQ(st["journal"]["last_seq"].get<uint64_t>(), 1u);
  EXPECT_EQ(st["state_hash"].get<std::string>(), ref[0].hash);
  EXPECT_TRUE(h.watcher().Call("watch")->ok);
  EXPECT_FALSE(h.replied());
  // Room again: the held ticks run, and the reply comes.
  h.ClearFaults();
  json reply;
  EXPECT_TRUE(h.Join(&reply));
  EXPECT_EQ(At(h.watcher()), ref[1]);
  EXPECT_TRUE(h.watcher().Call("status")->result["tick_error"].get<std::string>().empty());
  for (size_t i = 1; i < script.size(); ++i) {
    auto r = h.conn().Call(script[i].cmd, script[i].args, script[i].payload);
    ASSERT_TRUE(r.ok() && r->ok) << i;
  }
  EXPECT_EQ(At(h.conn()), ref.back());
  h.Close();
  ExpectKillRestartAt(h.saild(), ref.back());
}

// A stop while the live trees cannot grow: the held utterance is answered as
// persisted and resuming after the restart (its whole hops are in the
// shutdown snapshot's loop state), and the restarted daemon runs them before
// the next input applies, so the script ends where a clean daemon's does.
TEST_F(StorageFaultTest, StopWhileTicksAreHeldResumesAfterTheRestart) {
  const std::vector<Step> script = Script(8);
  const std::vector<Point> ref = Reference(dir_ + "/ref", script);
  ASSERT_EQ(ref.size(), script.size() + 1);
  HeldSay h(dir_);
  ASSERT_TRUE(h.Start()) << h.saild().log();
  h.Send(script[0]);
  EXPECT_EQ(h.saild().Terminate(), 0) << h.saild().log();
  json reply;
  ASSERT_TRUE(h.Join(&reply));
  EXPECT_EQ(reply.value("resumes_after_restart", false), true) << reply.dump();
  EXPECT_GT(reply.value("pending_samples", uint64_t{0}), 0u) << reply.dump();
  h.Close();
  // The restart has room again (faults are read on SIGUSR1 only).
  ASSERT_TRUE(h.saild().Start()) << h.saild().log();
  auto c2 = client::Connection::Open(h.saild().socket());
  ASSERT_TRUE(c2.ok());
  EXPECT_EQ(At(**c2).tick, 0u);
  for (size_t i = 1; i < script.size(); ++i) {
    auto r = (*c2)->Call(script[i].cmd, script[i].args, script[i].payload);
    ASSERT_TRUE(r.ok() && r->ok) << i;
    EXPECT_EQ(At(**c2), ref[i + 1]) << "after input " << i;
  }
  c2.value().reset();
  ExpectKillRestartAt(h.saild(), ref.back());
}

// Appends bytes to, or cuts bytes off, the newest journal segment.
std::string NewestSegment(const std::string& journal_dir) {
  std::string newest;
  for (const auto& e : fs::directory_iterator(journal_dir)) {
    if (e.path().extension() == ".jnl" && e.path().string() > newest) newest = e.path().string();
  }
  return newest;
}

TEST_F(StorageFaultTest, TornJournalTailIsCutAtRestart) {
  const std::vector<Step> script = Script(12);
  const std::vector<Point> ref = Reference(dir_ + "/ref", script);
  SaildProcess d(dir_ + "/mem");
  ASSERT_TRUE(d.Start());
  {
    auto c = client::Connection::Open(d.socket());
    ASSERT_TRUE(c.ok());
    for (size_t i = 0; i < 6; ++i) ASSERT_TRUE((*c)->Call(script[i].cmd, script[i].args, script[i].payload)->ok);
    ASSERT_TRUE((*c)->Call("snapshot.create")->ok);
    for (size_t i = 6; i < script.size(); ++i) {
      ASSERT_TRUE((*c)->Call(script[i].cmd, script[i].args, script[i].payload)->ok);
    }
    EXPECT_EQ(At(**c), ref.back());
  }
  d.Kill();
  const std::string seg = NewestSegment(d.memory() + "/journal");
  ASSERT_FALSE(seg.empty());
  // 1. Half a record after the last one (a crash mid-append): cut, nothing lost.
  {
    std::ofstream f(seg, std::ios::app | std::ios::binary);
    const char junk[19] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19};
    f.write(junk, sizeof junk);
  }
  ASSERT_TRUE(d.Start()) << d.log();
  {
    auto c = client::Connection::Open(d.socket());
    EXPECT_EQ(At(**c), ref.back());
  }
  EXPECT_NE(d.log().find("journal: cut a"), std::string::npos) << d.log();
  d.Kill();
  // 2. The last record cut short (its write was torn): the state is the one
  // after the records before it; re-sending it (same --id) completes the run.
  const uint64_t size = fs::file_size(seg);
  fs::resize_file(seg, size - 7);
  ASSERT_TRUE(d.Start()) << d.log();
  auto c = client::Connection::Open(d.socket());
  EXPECT_EQ(At(**c), ref[script.size() - 1]);
  const Step& last = script.back();
  auto r = (*c)->Call(last.cmd, last.args, last.payload);
  ASSERT_TRUE(r.ok() && r->ok);
  EXPECT_FALSE(r->result.value("duplicate", false));
  EXPECT_EQ(At(**c), ref.back());
  d.Kill();
}

}  // namespace
}  // namespace sail::testing
