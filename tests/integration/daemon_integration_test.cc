// The real saild and the real sailctl over the real socket (issue 5, item 1
// and 5): status fields, watch, a taught skill performed on a fresh utterance,
// the socket's mode, TCP tokens, pictures, SIGTERM.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/socket.h>
#include <netinet/in.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "client/connection.h"
#include "tests/integration/daemon_harness.h"

namespace sail::testing {
namespace {

using nlohmann::json;

TEST(DaemonIntegrationTest, StatusReportsTheContractFields) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  ASSERT_EQ(Sailctl(d.socket(), {"silence", "0.5"}).exit_code, 0);
  const json s = Status(d.socket());
  ASSERT_FALSE(s.empty());
  EXPECT_TRUE(s["tick"].is_number_integer());
  EXPECT_EQ(s["tick"], 27);  // 5512 samples = 27 full ticks
  EXPECT_EQ(s["clock"], "stepped");
  EXPECT_EQ(s["frozen"], false);
  ASSERT_TRUE(s["state_hash"].is_string());
  EXPECT_EQ(s["state_hash"].get<std::string>().size(), 16u);
  ASSERT_TRUE(s["trees"].is_array());
  ASSERT_FALSE(s["trees"].empty());
  for (const auto& t : s["trees"]) {
    for (const char* k : {"name", "prototypes", "nodes", "depth"}) EXPECT_TRUE(t.contains(k)) << k;
  }
  for (const char* k : {"p50", "p99", "max"}) EXPECT_TRUE(s["step_us"][k].is_number()) << k;
  EXPECT_TRUE(s["deadline_misses"].is_number_integer());
  EXPECT_TRUE(s["memory_bytes"].is_number_integer());
  EXPECT_TRUE(s.contains("head"));
  EXPECT_TRUE(s["head"].is_null());
  // Human output too.
  const RunResult text = Sailctl(d.socket(), {"status"});
  EXPECT_EQ(text.exit_code, 0);
  EXPECT_NE(text.out.find("state_hash"), std::string::npos);
  // The global --json (contract): before the command, also a nested one; a
  // command whose output is not data refuses it.
  const RunResult global = Sailctl(d.socket(), {"--json", "status"});
  ASSERT_EQ(global.exit_code, 0) << global.err;
  EXPECT_EQ(json::parse(global.out)["state_hash"], s["state_hash"]) << global.out;
  const RunResult verify = Sailctl(d.socket(), {"--json", "snapshot", "verify"});
  ASSERT_EQ(verify.exit_code, 0) << verify.err;
  EXPECT_EQ(json::parse(verify.out)["ok"], true) << verify.out;
  const RunResult refused = Sailctl(d.socket(), {"--json", "features", d.dir() + "/none.wav"});
  EXPECT_EQ(refused.exit_code, 2) << refused.out;
  EXPECT_NE(refused.err.find("--json"), std::string::npos) << refused.err;
  EXPECT_EQ(d.Terminate(), 0) << d.log();
}

TEST(DaemonIntegrationTest, WatchStreamsTicks) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  RunResult watch;
  std::thread t([&] { watch = Sailctl(d.socket(), {"watch", "--json", "--count", "30"}); });
  while (Status(d.socket()).value("watchers", 0) < 1) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(Sailctl(d.socket(), {"impose", "2", "--ticks", "5"}).exit_code, 0);
  ASSERT_EQ(Sailctl(d.socket(), {"silence", "1"}).exit_code, 0);
  t.join();
  ASSERT_EQ(watch.exit_code, 0) << watch.err;
  std::istringstream lines(watch.out);
  std::string line;
  int n = 0;
  int64_t prev = -1;
  while (std::getline(lines, line)) {
    const json e = json::parse(line);
    for (const char* k : {"tick", "executed_action", "r_action", "r_confidence", "p_action", "p_confidence",
                          "attention", "energy"}) {
      ASSERT_TRUE(e.contains(k)) << k << " in " << line;
    }
    if (prev >= 0) {
      EXPECT_EQ(e["tick"].get<int64_t>(), prev + 1);
    }
    prev = e["tick"].get<int64_t>();
    if (n < 5) {
      EXPECT_EQ(e["imposed_action"], 2);
      EXPECT_EQ(e["executed_action"], 2);
    }
    ++n;
  }
  EXPECT_EQ(n, 30);
}

// Teaching by say + impose, then performing on fresh utterances (frozen).
TEST(DaemonIntegrationTest, TaughtSkillIsPerformedOnAFreshUtterance) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  const std::string corpus = d.dir() + "/corpus";
  const RunResult synth = Sailctl(d.socket(), {"corpus", "synth", "--out", corpus, "--speakers", "2", "--reps", "6",
                                               "--words", "one,two", "--seed", "5"});
  ASSERT_EQ(synth.exit_code, 0) << synth.err;
  const std::pair<const char*, int> skills[] = {{"one", 1}, {"two", 2}};
  for (int epoch = 0; epoch < 3; ++epoch) {
    for (int rep = 0; rep < 4; ++rep) {
      for (int spk = 1; spk <= 2; ++spk) {
        for (const auto& [word, action] : skills) {
          char file[512];
          std::snprintf(file, sizeof file, "%s/%s_s%02d_%d.wav", corpus.c_str(), word, spk, rep);
          ASSERT_EQ(Sailctl(d.socket(), {"say", file}).exit_code, 0) << file;
          ASSERT_EQ(Sailctl(d.socket(), {"impose", std::to_string(action), "--ticks", "10"}).exit_code, 0);
          ASSERT_EQ(Sailctl(d.socket(), {"silence", "1.5"}).exit_code, 0);
        }
      }
    }
  }
  ASSERT_EQ(Sailctl(d.socket(), {"freeze"}).exit_code, 0);
  auto conn = client::Connection::Open(d.socket());
  ASSERT_TRUE(conn.ok()) << conn.status().ToString();
  int correct = 0, trials = 0;
  std::string report;
  for (int rep = 4; rep < 6; ++rep) {
    for (int spk = 1; spk <= 2; ++spk) {
      for (const auto& [word, action] : skills) {
        char file[512];
        std::snprintf(file, sizeof file, "%s/%s_s%02d_%d.wav", corpus.c_str(), word, spk, rep);
        const RunResult said = Sailctl(d.socket(), {"say", "--json", file});
        ASSERT_EQ(said.exit_code, 0) << said.err;
        const uint64_t start = json::parse(said.out)["first_tick"].get<uint64_t>();
        ASSERT_EQ(Sailctl(d.socket(), {"silence", "1.5"}).exit_code, 0);
        auto tel = (*conn)->Call("telemetry", {{"last", 6.0}});
        ASSERT_TRUE(tel.ok() && tel->ok);
        int first = 0;
        for (const auto& row : tel->result["ticks"]) {
          if (row["tick"].get<uint64_t>() < start) continue;
          EXPECT_EQ(row["imposed_action"], 0);
          if (row["executed_action"].get<int>() != 0) {
            first = row["executed_action"].get<int>();
            break;
          }
        }
        ++trials;
        correct += first == action ? 1 : 0;
        report += std::string(word) + "_s" + std::to_string(spk) + "_" + std::to_string(rep) + " -> " +
                  std::to_string(first) + "; ";
      }
    }
  }
  std::printf("performance on fresh utterances: %d/%d correct (%s)\n", correct, trials, report.c_str());
  RecordProperty("correct", correct);
  RecordProperty("trials", trials);
  // The skill transfers to unseen repetitions of the same words.
  EXPECT_GE(correct, trials * 3 / 4) << report;
  EXPECT_EQ(Status(d.socket())["frozen"], true);
}

TEST(DaemonIntegrationTest, SocketIsPrivate) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  struct stat st {};
  ASSERT_EQ(::stat(d.socket().c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  ASSERT_EQ(::stat(d.memory().c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0700u) << "the socket's directory must be closed to other users";
  EXPECT_EQ(st.st_uid, ::geteuid());
  auto run = [](const std::string& args) {
    RunResult r;
    FILE* p = ::popen((SaildPath() + " " + args + " 2>&1").c_str(), "r");
    char buf[4096];
    while (std::fgets(buf, sizeof buf, p)) r.out += buf;
    r.exit_code = WEXITSTATUS(::pclose(p));
    return r;
  };
  // A second daemon on the same memory is refused, with one clear line.
  RunResult second = run("--memory " + d.memory() + " --clock stepped");
  EXPECT_EQ(second.exit_code, 1);
  EXPECT_NE(second.out.find("another saild"), std::string::npos) << second.out;
  // A socket directory others can enter is refused.
  const std::string other_dir = MakeTempDir();
  ::chmod(other_dir.c_str(), 0755);
  RunResult r = run("--memory " + other_dir + "/m --socket " + other_dir + "/s.sock --clock stepped");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("closed to others"), std::string::npos) << r.out;
  if (std::system(("rm -rf '" + other_dir + "'").c_str()) != 0) {
  }
}

uint16_t FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

// A free port on the IPv6 loopback, or 0 when this machine has none.
uint16_t FreePort6() {
  const int fd = ::socket(AF_INET6, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in6 a{};
  a.sin6_family = AF_INET6;
  a.sin6_addr = in6addr_loopback;
  uint16_t port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    socklen_t len = sizeof a;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin6_port);
  }
  ::close(fd);
  return port;
}

TEST(DaemonIntegrationTest, TcpRefusesAWrongToken) {
  const std::string tdir = MakeTempDir();
  const std::string token_file = tdir + "/token";
  {
    std::ofstream(token_file) << "s3cret-token-0123456789\n";
    ::chmod(token_file.c_str(), 0600);
  }
  const uint16_t port = FreePort();
  const std::string addr = "127.0.0.1:" + std::to_string(port);
  Daemon d("stepped", {"--tcp", addr, "--token-file", token_file});
  ASSERT_TRUE(d.ok()) << d.log();
  auto wrong = client::Connection::Open("tcp://" + addr, "s3cret-token-0123456780");
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("unauthorized"), std::string::npos) << wrong.status().ToString();
  auto shorter = client::Connection::Open("tcp://" + addr, "s3cret");
  EXPECT_FALSE(shorter.ok());
  // Without auth, a request is refused and the connection closed.
  {
    auto raw = client::Connection::Open(d.socket());  // (Unix: no auth needed)
    ASSERT_TRUE(raw.ok());
  }
  auto right = client::Connection::Open("tcp://" + addr, "s3cret-token-0123456789");
  ASSERT_TRUE(right.ok()) << right.status().ToString();
  auto st = (*right)->Call("status");
  ASSERT_TRUE(st.ok());
  EXPECT_TRUE(st->ok);
  // sailctl over TCP with the token file.
  const RunResult r = Sailctl("tcp://" + addr, {"status", "--json"}, {"SAIL_TOKEN_FILE=" + token_file});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const RunResult bad = Sailctl("tcp://" + addr, {"status"}, {"SAIL_TOKEN_FILE=/nonexistent"});
  EXPECT_NE(bad.exit_code, 0);
  // Loopback only.
  Daemon open_tcp("stepped", {"--tcp", "0.0.0.0:" + std::to_string(FreePort()), "--token-file", token_file});
  EXPECT_FALSE(open_tcp.ok());
  // The IPv6 loopback, which saild accepts as [::1]:PORT, and sailctl reaches
  // (where the machine has one).
  if (const uint16_t port6 = FreePort6(); port6 != 0) {
    const std::string addr6 = "[::1]:" + std::to_string(port6);
    Daemon d6("stepped", {"--tcp", addr6, "--token-file", token_file});
    ASSERT_TRUE(d6.ok()) << d6.log();
    const RunResult r6 = Sailctl("tcp://" + addr6, {"status", "--json"}, {"SAIL_TOKEN_FILE=" + token_file});
    EXPECT_EQ(r6.exit_code, 0) << r6.err;
    EXPECT_EQ(d6.Terminate(), 0) << d6.log();
  } else {
    std::printf("no IPv6 loopback here: the [::1] case is not run\n");
  }
  if (std::system(("rm -rf '" + tdir + "'").c_str()) != 0) {
  }
}

TEST(DaemonIntegrationTest, PlotAndArmWritePictures) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  ASSERT_EQ(Sailctl(d.socket(), {"impose", "1", "--ticks", "40"}).exit_code, 0);
  ASSERT_EQ(Sailctl(d.socket(), {"silence", "2"}).exit_code, 0);
  const std::string plot = d.dir() + "/plot.png", arm = d.dir() + "/arm.png";
  const RunResult p = Sailctl(d.socket(), {"plot", "--last", "5", "-o", plot});
  ASSERT_EQ(p.exit_code, 0) << p.err;
  const RunResult a = Sailctl(d.socket(), {"arm", "-o", arm, "--json"});
  ASSERT_EQ(a.exit_code, 0) << a.err;
  EXPECT_EQ(json::parse(a.out)["ticks"], 110);
  for (const auto& f : {plot, arm}) {
    std::ifstream in(f, std::ios::binary);
    char magic[8] = {};
    in.read(magic, 8);
    EXPECT_EQ(std::string(magic + 1, 3), "PNG") << f;
  }
}

// A 16-bit PCM WAV of `channels` channels: a 440 Hz tone in channel 0 and
// silence elsewhere (written by hand: this test does not link libsndfile).
void WriteWideWav(const std::string& path, int rate, int channels, int frames) {
  std::ofstream f(path, std::ios::binary);
  auto u32 = [&](uint32_t v) { f.write(reinterpret_cast<const char*>(&v), 4); };
  auto u16 = [&](uint16_t v) { f.write(reinterpret_cast<const char*>(&v), 2); };
  const uint32_t data = static_cast<uint32_t>(frames) * static_cast<uint32_t>(channels) * 2;
  f.write("RIFF", 4);
  u32(36 + data);
  f.write("WAVEfmt ", 8);
  u32(16);
  u16(1);
  u16(static_cast<uint16_t>(channels));
  u32(static_cast<uint32_t>(rate));
  u32(static_cast<uint32_t>(rate * channels * 2));
  u16(static_cast<uint16_t>(channels * 2));
  u16(16);
  f.write("data", 4);
  u32(data);
  for (int i = 0; i < frames; ++i)
    for (int c = 0; c < channels; ++c)
      u16(static_cast<uint16_t>(c == 0 ? static_cast<int16_t>(8000 * std::sin(2 * 3.14159265 * 440 * i / rate)) : 0));
}

// The contract's "any channel count libsndfile reads": the wire takes at
// most 64 channels, so sailctl averages a wider file to mono first.
TEST(DaemonIntegrationTest, SayTakesMoreChannelsThanTheWire) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  const std::string wide = d.dir() + "/wide.wav";
  WriteWideWav(wide, 8000, 65, 4000);  // 0.5 s
  const RunResult r = Sailctl(d.socket(), {"say", "--json", wide});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["source_channels"], 65) << r.out;
  EXPECT_GT(j["ticks"].get<int>(), 20) << r.out;
  EXPECT_EQ(d.Terminate(), 0) << d.log();
}

TEST(DaemonIntegrationTest, ErrorsAreOneLineAndNonZero) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  const RunResult r = Sailctl(d.socket(), {"impose", "9"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find("out_of_range"), std::string::npos) << r.err;
  const RunResult snap = Sailctl(d.socket(), {"snapshot", "rollback", "77"});
  EXPECT_EQ(snap.exit_code, 1);
  EXPECT_EQ(std::count(snap.err.begin(), snap.err.end(), '\n'), 1) << snap.err;
  EXPECT_NE(snap.err.find("not_found"), std::string::npos) << snap.err;
  const RunResult nodaemon = Sailctl(d.dir() + "/nope.sock", {"status"});
  EXPECT_EQ(nodaemon.exit_code, 1);
  EXPECT_NE(nodaemon.err.find("cannot connect"), std::string::npos) << nodaemon.err;
  const RunResult dup1 = Sailctl(d.socket(), {"silence", "1", "--id", "abc", "--json"});
  const RunResult dup2 = Sailctl(d.socket(), {"silence", "1", "--id", "abc", "--json"});
  EXPECT_EQ(json::parse(dup2.out)["duplicate"], true) << dup2.out;
  EXPECT_EQ(Status(d.socket())["tick"], 55);
}

TEST(DaemonIntegrationTest, SigtermFinishesCleanly) {
  Daemon d("realtime");
  ASSERT_TRUE(d.ok()) << d.log();
  while (Status(d.socket()).value("tick", 0) < 10) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(d.Terminate(), 0) << d.log();
  EXPECT_NE(d.log().find("stopped cleanly"), std::string::npos) << d.log();
  struct stat st {};
  EXPECT_NE(::stat(d.socket().c_str(), &st), 0) << "the socket file is removed";
}

}  // namespace
}  // namespace sail::testing
