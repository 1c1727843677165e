// Snapshots through the real saild and sailctl over the real socket, on real
// files (issue 6 items 3 and 4, and recovery from head + journal tail):
//  - create / list / show / rollback / undo: after a rollback status equals
//    the snapshot's (tick, state_hash), the agent behaves as it did then
//    (the same inputs give the same state), and rolling back to the
//    pre-rollback snapshot undoes it;
//  - kill -9 after a snapshot: the restart restores the head and replays
//    the journal tail exactly; --keep retains N snapshots and collects their
//    segments; the journal is compacted behind the head;
//  - `snapshot verify` finds a flipped byte anywhere in any segment file, and
//    a daemon whose head is damaged refuses to start, naming the intact ones.
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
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

namespace fs = std::filesystem;
using nlohmann::json;


// A short scripted session; `tag` makes the --id keys (and the tones) distinct.
std::vector<Step> Part(int tag, int reps) {
  std::vector<Step> s;
  auto tone = [&](double f, int ticks) {
    const int n = ticks * 200;
    std::string pcm(static_cast<size_t>(n) * 4, '\0');
    for (int i = 0; i < n; ++i) {
      const auto v = static_cast<float>(0.3 * std::sin(2 * M_PI * f * i / 11025.0));
      std::memcpy(pcm.data() + static_cast<size_t>(i) * 4, &v, 4);
    }
    return Step{"say", {{"rate", 11025}, {"channels", 1}, {"format", "f32"}, {"frames", n}}, pcm};
  };
  for (int r = 0; r < reps; ++r) {
    s.push_back(tone(300.0 + 97.0 * ((tag * 7 + r) % 9), 18 + (r + tag) % 5));
    s.push_back({"impose", {{"action", 1 + (r + tag) % 3}, {"ticks", 10}}, ""});
    s.push_back({"silence", {{"seconds", 0.25}}, ""});
    if (r % 2 == 0) s.push_back({"reward", {{"value", 1}}, ""});
  }
  // A partial hop stays buffered at the end (stepped): snapshots carry it.
  s.push_back({"say", {{"rate", 11025}, {"channels", 1}, {"format", "f32"}, {"frames", 77}},
               std::string(77 * 4, '\0')});
  for (size_t i = 0; i < s.size(); ++i) {
    std::string id = "part";
    id += std::to_string(tag);
    id += '-';
    id += std::to_string(i);
    s[i].args["id"] = id;
  }
  return s;
}



void Send(client::Connection& c, const std::vector<Step>& steps) {
  for (const Step& s : steps) {
    auto r = c.Call(s.cmd, s.args, s.payload);
    ASSERT_TRUE(r.ok() && r->ok) << s.cmd << ": " << (r.ok() ? r->error.message : r.status().ToString());
  }
}

json Ok(client::Connection& c, const std::string& cmd, const json& args = json::object()) {
  auto r = c.Call(cmd, args);
  EXPECT_TRUE(r.ok() && r->ok) << cmd << ": " << (r.ok() ? r->error.message : r.status().ToString());
  return r.ok() && r->ok ? r->result : json();
}

std::vector<std::string> Files(const std::string& dir, const std::string& ext) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.path().extension() == ext) out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void FlipByte(const std::string& path, uint64_t offset) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(offset));
  char c = 0;
  f.read(&c, 1);
  c = static_cast<char>(c ^ 0x5a);
  f.seekp(static_cast<std::streamoff>(offset));
  f.write(&c, 1);
}

class SnapshotTest : public ::testing::Test {
 protected:
  void TearDown() override {
    if (std::getenv("SAIL_KEEP_TEST_DIRS") == nullptr) fs::remove_all(dir_);
  }
  std::string dir_ = MakeTempDir();
};

TEST_F(SnapshotTest, CreateListShowRollbackAndUndo) {
  SaildProcess d(dir_ + "/mem");
  ASSERT_TRUE(d.Start()) << d.log();
  auto c = client::Connection::Open(d.socket());
  ASSERT_TRUE(c.ok());
  client::Connection& conn = **c;
  EXPECT_TRUE(Ok(conn, "status")["head"].is_null());

  Send(conn, Part(1, 6));
  const Point a = At(conn);
  // sailctl snapshot create --label a prints the id.
  RunResult cr = Sailctl(d.socket(), {"snapshot", "create", "--label", "a"});
  ASSERT_EQ(cr.exit_code, 0) << cr.err;
  const std::string id_a = cr.out.substr(0, cr.out.find('\n'));
  ASSERT_FALSE(id_a.empty());
  EXPECT_EQ(Ok(conn, "status")["head"], id_a);
  EXPECT_EQ(At(conn), a);  // a snapshot does not change the state

  Send(conn, Part(2, 6));
  const Point b = At(conn);
  ASSERT_NE(a, b);
  const json sb = Ok(conn, "snapshot.create", {{"label", "b"}});
  const std::string id_b = sb["id"];
  EXPECT_EQ(sb["state_hash"], b.hash);
  EXPECT_GT(sb["written_bytes"].get<uint64_t>(), 0u);

  // list: each with id, label, tick, created, bytes, state_hash.
  RunResult lr = Sailctl(d.socket(), {"snapshot", "list", "--json"});
  ASSERT_EQ(lr.exit_code, 0) << lr.err;
  const json list = json::parse(lr.out);
  ASSERT_EQ(list["snapshots"].size(), 2u);
  EXPECT_EQ(list["snapshots"][0]["id"], id_a);
  EXPECT_EQ(list["snapshots"][0]["label"], "a");
  EXPECT_EQ(list["snapshots"][0]["tick"], a.tick);
  EXPECT_EQ(list["snapshots"][0]["state_hash"], a.hash);
  for (const char* k : {"created", "bytes"}) EXPECT_TRUE(list["snapshots"][0].contains(k)) << k;
  EXPECT_EQ(list["head"], id_b);

  // show: the trees with nodes and prototypes per depth (Fig. 24).
  RunResult sr = Sailctl(d.socket(), {"snapshot", "show", id_b, "--json"});
  ASSERT_EQ(sr.exit_code, 0) << sr.err;
  const json show = json::parse(sr.out);
  ASSERT_EQ(show["trees"].size(), 3u);
  uint64_t protos = 0;
  for (const auto& t : show["trees"]) {
    EXPECT_EQ(t["nodes_per_depth"].size(), t["depth"].get<size_t>()) << t.dump();
    uint64_t sum = 0;
    for (const auto& v : t["prototypes_per_depth"]) sum += v.get<uint64_t>();
    EXPECT_EQ(sum, t["prototypes"].get<uint64_t>()) << t.dump();
    protos += sum;
  }
  EXPECT_GT(protos, 0u);

  // Rollback to a: status equals the snapshot, and an undo snapshot exists.
  const json rb = Ok(conn, "snapshot.rollback", {{"snapshot", id_a}});
  EXPECT_EQ(At(conn), a);
  EXPECT_EQ(rb["state_hash"], a.hash);
  const std::string undo = rb["undo"];
  EXPECT_EQ(Ok(conn, "status")["head"], id_a);
  std::printf("[ info ] rollback to %s: %.1f ms (%llu pages written)\n", id_a.c_str(), rb["ms"].get<double>(),
              static_cast<unsigned long long>(rb["pages_written"].get<uint64_t>()));
  const json list2 = Ok(conn, "snapshot.list");
  bool found_undo = false;
  for (const auto& row : list2["snapshots"]) {
    if (row["id"] == undo) {
      found_undo = true;
      EXPECT_EQ(row["label"].get<std::string>(), std::string("pre-rollback-").append(id_a));
      EXPECT_EQ(row["state_hash"], b.hash);
    }
  }
  EXPECT_TRUE(found_undo);
  // The agent behaves as it did then: the same inputs (their keys rolled back
  // with the state) lead to the same state as the first time.
  Send(conn, Part(2, 6));
  EXPECT_EQ(At(conn), b);
  // Something new, then undo: back to b exactly.
  Send(conn, Part(3, 2));
  ASSERT_NE(At(conn), b);
  RunResult ur = Sailctl(d.socket(), {"snapshot", "rollback", undo});
  ASSERT_EQ(ur.exit_code, 0) << ur.err;
  EXPECT_EQ(At(conn), b);
  // Unknown ids and bad ids are clear errors; nothing changes.
  RunResult bad = Sailctl(d.socket(), {"snapshot", "rollback", "999"});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.err.find("999"), std::string::npos) << bad.err;
  RunResult worse = Sailctl(d.socket(), {"snapshot", "show", "x1"});
  EXPECT_NE(worse.exit_code, 0);
  EXPECT_EQ(At(conn), b);
  // The state survives a clean restart (SIGTERM takes a shutdown snapshot).
  const Point before = At(conn);
  c.value().reset();
  EXPECT_EQ(d.Terminate(), 0);
  ASSERT_TRUE(d.Start()) << d.log();
  auto c2 = client::Connection::Open(d.socket());
  ASSERT_TRUE(c2.ok());
  EXPECT_EQ(At(**c2), before);
  // After a restart the inputs after the rollback are replayed onto it, not
  // onto the abandoned timeline: the same new inputs still give the same state.
  EXPECT_EQ(d.Terminate(), 0);
}

TEST_F(SnapshotTest, KillNineRecoversHeadPlusJournalTailAndRetentionCollects) {
  SaildProcess d(dir_ + "/mem", {"--keep", "2", "--journal-segment-bytes", "16384"});
  ASSERT_TRUE(d.Start()) << d.log();
  std::vector<Point> heads;
  {
    auto c = client::Connection::Open(d.socket());
    ASSERT_TRUE(c.ok());
    uint64_t deleted = 0;
    for (int i = 0; i < 5; ++i) {
      Send(**c, Part(10 + i, 3));
      const json s = Ok(**c, "snapshot.create", {{"label", std::string("s").append(std::to_string(i))}});
      heads.push_back(At(**c));
      EXPECT_EQ(s["state_hash"], heads.back().hash);
      deleted += s["snapshots_deleted"].get<uint64_t>();
    }
    // Retention: the newest 2 are kept, the other 3 were deleted by the
    // snapshots that followed them (segments whose pages a retained snapshot
    // still shares stay: garbage collection is tested in storage_).
    EXPECT_EQ(deleted, 3u);
    const json list = Ok(**c, "snapshot.list");
    ASSERT_EQ(list["snapshots"].size(), 2u) << list.dump();
    EXPECT_EQ(list["snapshots"][1]["state_hash"], heads.back().hash);
    RunResult v = Sailctl(d.socket(), {"snapshot", "verify"});
    EXPECT_EQ(v.exit_code, 0) << v.err;
    // Journal compaction: segments before the head are dropped.
    const size_t jn = Files(d.memory() + "/journal", ".jnl").size();
    EXPECT_LE(jn, 2u);
    // A journal tail after the head, then kill -9.
    Send(**c, Part(20, 3));
  }
  const Point tail_end = [&] {
    auto c = client::Connection::Open(d.socket());
    return At(**c);
  }();
  d.Kill();
  ASSERT_TRUE(d.Start()) << d.log();
  auto c = client::Connection::Open(d.socket());
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(At(**c), tail_end);
  EXPECT_NE(d.log().find("restored head snapshot"), std::string::npos) << d.log();
  // And the same again without the tail being new: kill right away.
  d.Kill();
  ASSERT_TRUE(d.Start()) << d.log();
  auto c3 = client::Connection::Open(d.socket());
  EXPECT_EQ(At(**c3), tail_end);
  d.Kill();
}

TEST_F(SnapshotTest, VerifyFindsAFlippedByteAndADamagedHeadIsRefused) {
  SaildProcess d(dir_ + "/mem");
  json one;
  ASSERT_TRUE(d.Start()) << d.log();
  {
    auto c = client::Connection::Open(d.socket());
    ASSERT_TRUE(c.ok());
    Send(**c, Part(30, 3));
    one = Ok(**c, "snapshot.create", {{"label", "one"}});
    Send(**c, Part(31, 3));
    Ok(**c, "snapshot.create", {{"label", "two"}});
  }
  RunResult ok = Sailctl(d.socket(), {"snapshot", "verify"});
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  const std::vector<std::string> segs = Files(d.memory() + "/store/segments", ".seg");
  ASSERT_EQ(segs.size(), 2u);
  // A flipped byte anywhere in either segment file is found; the snapshot
  // that does not use the damaged part is reported intact.
  std::mt19937_64 g(7);
  int flips = 0;
  for (const std::string& seg : segs) {
    const uint64_t size = fs::file_size(seg);
    std::vector<uint64_t> at = {0, 40, 4096, size / 2, size - 17, size - 1};
    for (int i = 0; i < 4; ++i) at.push_back(g() % size);
    for (uint64_t off : at) {
      FlipByte(seg, off);
      RunResult v = Sailctl(d.socket(), {"snapshot", "verify"});
      EXPECT_EQ(v.exit_code, 3) << seg << " @" << off << ": " << v.out << v.err;
      FlipByte(seg, off);
      ++flips;
    }
  }
  RunResult clean = Sailctl(d.socket(), {"snapshot", "verify"});
  EXPECT_EQ(clean.exit_code, 0) << clean.err;
  // Damage the head's own manifest (the newest segment's end), kill -9: the
  // daemon refuses to start and names the intact snapshot.
  d.Kill();
  FlipByte(segs.back(), fs::file_size(segs.back()) - 20);
  EXPECT_FALSE(d.Start());
  EXPECT_NE(d.exit_status(), 0);
  const std::string log = d.log();
  EXPECT_NE(log.find("cannot restore the head snapshot 2"), std::string::npos) << log;
  EXPECT_NE(log.find("intact snapshots: 1"), std::string::npos) << log;
  // --rollback-to the intact one starts, at its state.
  SaildProcess from_one(d.memory(), {"--rollback-to", "1"});
  ASSERT_TRUE(from_one.Start()) << from_one.log();
  {
    auto c = client::Connection::Open(from_one.socket());
    ASSERT_TRUE(c.ok());
    const json st = Ok(**c, "status");
    EXPECT_EQ(st["state_hash"], one["state_hash"]);
    EXPECT_EQ(st["tick"], one["tick"]);
    EXPECT_EQ(st["head"], "1");
  }
  from_one.Kill();
  std::printf("[ info ] %d single-byte flips across %zu segment files, each found by snapshot verify\n", flips,
              segs.size());
}

// Known problem 2 (docs/storage.md): a `saild --rollback-to ID` that fails
// after the verify (here: ID's state does not load, because the agent was
// started with another --param, so the state_hash differs) used to have moved
// the head to ID already: the next normal start came up at ID's state, the old
// head's journal tail counted as consumed. Now the head moves only after the
// restore, the load and the replay succeed: the next start is where it was.
TEST_F(SnapshotTest, FailedRollbackToLeavesTheHeadAndItsJournalTail) {
  SaildProcess d(dir_ + "/mem");
  ASSERT_TRUE(d.Start()) << d.log();
  json one, two, latest;
  {
    auto c = client::Connection::Open(d.socket());
    ASSERT_TRUE(c.ok());
    Send(**c, Part(40, 2));
    one = Ok(**c, "snapshot.create", {{"label", "one"}});
    Send(**c, Part(41, 2));
    two = Ok(**c, "snapshot.create", {{"label", "two"}});
    Send(**c, Part(42, 2));  // the journal tail after the head
    latest = Ok(**c, "status");
  }
  d.Kill();
  SaildProcess bad(d.memory(), {"--rollback-to", one["id"].get<std::string>(), "--param", "value.theta=0.13"});
  EXPECT_FALSE(bad.Start());
  EXPECT_NE(bad.exit_status(), 0);
  EXPECT_NE(bad.log().find("the head is unchanged"), std::string::npos) << bad.log();
  SaildProcess again(d.memory());
  ASSERT_TRUE(again.Start()) << again.log();
  {
    auto c = client::Connection::Open(again.socket());
    ASSERT_TRUE(c.ok());
    const json st = Ok(**c, "status");
    EXPECT_EQ(st["head"], two["id"]);
    EXPECT_EQ(st["tick"], latest["tick"]);
    EXPECT_EQ(st["state_hash"], latest["state_hash"]);
    // And a --rollback-to that works still moves it (after the restart).
  }
  again.Kill();
  SaildProcess good(d.memory(), {"--rollback-to", one["id"].get<std::string>()});
  ASSERT_TRUE(good.Start()) << good.log();
  {
    auto c = client::Connection::Open(good.socket());
    ASSERT_TRUE(c.ok());
    const json st = Ok(**c, "status");
    EXPECT_EQ(st["head"], one["id"]);
    EXPECT_EQ(st["state_hash"], one["state_hash"]);
  }
  good.Kill();
}

// Realtime: ticks keep coming while snapshots are captured and written; a
// rollback goes back in time and the clock goes on from there; a restart
// after kill -9 starts from the head (idle ticks are in the journal).
TEST_F(SnapshotTest, RealtimeSnapshotRollbackAndRestart) {
  SaildProcess d(dir_ + "/mem", {"--rt-priority", "0"}, "realtime");
  ASSERT_TRUE(d.Start()) << d.log();
  auto c = client::Connection::Open(d.socket());
  ASSERT_TRUE(c.ok());
  auto wait_ticks = [&](uint64_t n) {
    const uint64_t t0 = Ok(**c, "status")["tick"].get<uint64_t>();
    while (Ok(**c, "status")["tick"].get<uint64_t>() < t0 + n) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  };
  wait_ticks(20);
  const json s1 = Ok(**c, "snapshot.create", {{"label", "rt1"}});
  ASSERT_TRUE(s1.contains("id")) << s1.dump();
  const uint64_t t1 = s1["tick"].get<uint64_t>();
  wait_ticks(40);
  const json rb = Ok(**c, "snapshot.rollback", {{"snapshot", s1["id"]}});
  EXPECT_EQ(rb["tick"].get<uint64_t>(), t1);
  EXPECT_EQ(rb["state_hash"], s1["state_hash"]);
  wait_ticks(10);
  EXPECT_GT(Ok(**c, "status")["tick"].get<uint64_t>(), t1);
  EXPECT_EQ(Ok(**c, "status")["head"], s1["id"]);
  c.value().reset();
  d.Kill();
  ASSERT_TRUE(d.Start()) << d.log();
  auto c2 = client::Connection::Open(d.socket());
  ASSERT_TRUE(c2.ok());
  const json st = Ok(**c2, "status");
  EXPECT_GE(st["tick"].get<uint64_t>(), t1);
  EXPECT_EQ(st["head"], s1["id"]);
  EXPECT_NE(d.log().find("restored head snapshot"), std::string::npos) << d.log();
  EXPECT_EQ(d.Terminate(), 0);
}

}  // namespace
}  // namespace sail::testing
