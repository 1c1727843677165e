// Bad input (issue 5, item 3), each against the real saild: the offender gets
// a clear error reply or a closed connection, the daemon goes on serving the
// others, and its state is unchanged (state_hash and tick equal).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#include "client/connection.h"
#include "protocol/frame.h"
#include "protocol/message.h"
#include "tests/integration/daemon_harness.h"

namespace sail::testing {
namespace {

using client::Connection;
using nlohmann::json;
using protocol::WireCode;

class BadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon_ = std::make_unique<Daemon>("stepped", std::vector<std::string>{"--idle-timeout", "0.5"});
    ASSERT_TRUE(daemon_->ok()) << daemon_->log();
    // Some learned state first, so an unchanged hash means something.
    ASSERT_EQ(Sailctl(daemon_->socket(), {"impose", "1", "--ticks", "20"}).exit_code, 0);
    ASSERT_EQ(Sailctl(daemon_->socket(), {"silence", "1"}).exit_code, 0);
    before_ = Status(daemon_->socket());
    ASSERT_FALSE(before_.empty());
  }
  void TearDown() override {
    // Another client is served, and nothing changed.
    const json after = Status(daemon_->socket());
    ASSERT_FALSE(after.empty()) << "the daemon stopped serving: " << daemon_->log();
    EXPECT_EQ(after["state_hash"], before_["state_hash"]);
    EXPECT_EQ(after["tick"], before_["tick"]);
    EXPECT_EQ(after["inputs_applied"], before_["inputs_applied"]);
  }
  std::unique_ptr<Connection> Connect() {
    auto c = Connection::Open(daemon_->socket());
    EXPECT_TRUE(c.ok()) << c.status().ToString();
    return c.ok() ? std::move(c).value() : nullptr;
  }
  // The next reply must be an error with this code.
  void ExpectError(Connection& c, WireCode code) {
    auto r = c.Receive();
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_FALSE(r->ok);
    EXPECT_EQ(r->error.code, code) << protocol::WireCodeName(r->error.code) << ": " << r->error.message;
    EXPECT_FALSE(r->error.message.empty());
  }
  // The connection is still usable.
  void ExpectAlive(Connection& c) {
    auto r = c.Call("ping");
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_TRUE(r->ok);
  }
  void ExpectClosed(Connection& c) {
    for (;;) {
      auto r = c.Receive();
      if (!r.ok()) return;  // EOF
    }
  }
  static std::string Prefix(uint32_t h, uint32_t p) {
    std::string s(8, '\0');
    for (int i = 0; i < 4; ++i) {
      s[static_cast<size_t>(i)] = static_cast<char>((h >> (8 * i)) & 0xff);
      s[static_cast<size_t>(4 + i)] = static_cast<char>((p >> (8 * i)) & 0xff);
    }
    return s;
  }
  static std::string F32(const std::vector<float>& v) {
    std::string s(v.size() * 4, '\0');
    std::memcpy(s.data(), v.data(), s.size());
    return s;
  }
  std::unique_ptr<Daemon> daemon_;
  json before_;
};

TEST_F(BadInputTest, OversizedFrame) {
  auto c = Connect();
  ASSERT_TRUE(c);
  ASSERT_TRUE(c->SendRaw(Prefix(protocol::kMaxRequestHeader + 1, 0)).ok());
  ExpectError(*c, WireCode::kBadFrame);
  ExpectClosed(*c);
  auto c2 = Connect();
  ASSERT_TRUE(c2->SendRaw(Prefix(10, protocol::kMaxRequestPayload + 1)).ok());
  ExpectError(*c2, WireCode::kBadFrame);
  ExpectClosed(*c2);
}

TEST_F(BadInputTest, LengthPrefixWithNoBody) {
  auto c = Connect();
  ASSERT_TRUE(c->SendRaw(Prefix(100, 0)).ok());
  ExpectError(*c, WireCode::kTimeout);  // after --idle-timeout
  ExpectClosed(*c);
}

TEST_F(BadInputTest, MalformedJson) {
  auto c = Connect();
  ASSERT_TRUE(c->SendRaw(protocol::EncodeFrame("{\"cmd\": \"status\",")).ok());
  ExpectError(*c, WireCode::kBadJson);
  ASSERT_TRUE(c->SendRaw(protocol::EncodeFrame("\xff\xfe garbage")).ok());
  ExpectError(*c, WireCode::kBadJson);
  ExpectAlive(*c);
}

TEST_F(BadInputTest, UnknownCommand) {
  auto c = Connect();
  ASSERT_TRUE(c->Send("self_destruct", json::object()).ok());
  ExpectError(*c, WireCode::kUnknownCommand);
  ExpectAlive(*c);
}

TEST_F(BadInputTest, WrongArgumentTypes) {
  auto c = Connect();
  ASSERT_TRUE(c->Send("impose", {{"action", "two"}}).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ASSERT_TRUE(c->Send("silence", {{"seconds", json::array({1})}}).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ASSERT_TRUE(c->Send("reward", {{"value", true}}).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ASSERT_TRUE(c->Send("impose", {{"action", 1}, {"ticks", 2.5}}).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ASSERT_TRUE(c->Send("silence", {{"seconds", 1}, {"until", "forever"}}).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ASSERT_TRUE(c->Send("silence", {{"seconds", 1}, {"until", 5}}).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ASSERT_TRUE(c->Send("silence", {{"seconds", 1}, {"executed", "yes"}}).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ExpectAlive(*c);
}

// "until": "idle" cuts a silence short at a tick the state decides; in
// realtime mode the daemon feeds silence itself, so it is refused there.
TEST(BadInputRealtimeTest, SilenceUntilIdleNeedsTheSteppedClock) {
  Daemon d("realtime");
  ASSERT_TRUE(d.ok()) << d.log();
  auto c = Connection::Open(d.socket());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  auto r = c.value()->Call("silence", {{"seconds", 1}, {"until", "idle"}});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->ok);
  EXPECT_EQ(r->error.code, WireCode::kFailedPrecondition) << r->error.message;
  EXPECT_NE(r->error.message.find("stepped"), std::string::npos) << r->error.message;
  auto ping = c.value()->Call("ping");
  ASSERT_TRUE(ping.ok());
  EXPECT_TRUE(ping->ok);
}

TEST_F(BadInputTest, OutOfRangeActions) {
  auto c = Connect();
  ASSERT_TRUE(c->Send("impose", {{"action", 5}}).ok());  // K = 4
  ExpectError(*c, WireCode::kOutOfRange);
  ASSERT_TRUE(c->Send("impose", {{"action", -1}}).ok());
  ExpectError(*c, WireCode::kOutOfRange);
  ASSERT_TRUE(c->Send("impose", {{"action", 1}, {"ticks", 0}}).ok());
  ExpectError(*c, WireCode::kOutOfRange);
  ASSERT_TRUE(c->Send("reward", {{"value", 0}}).ok());
  ExpectError(*c, WireCode::kOutOfRange);
  ExpectAlive(*c);
}

TEST_F(BadInputTest, NanAndInfiniteAudio) {
  auto c = Connect();
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                    -std::numeric_limits<float>::infinity()}) {
    std::vector<float> pcm(800, 0.1f);
    pcm[417] = bad;
    ASSERT_TRUE(c->Send("say", {{"rate", 8000}, {"channels", 1}, {"format", "f32"}, {"frames", 800}}, F32(pcm)).ok());
    auto r = c->Receive();
    ASSERT_TRUE(r.ok());
    EXPECT_FALSE(r->ok);
    EXPECT_EQ(r->error.code, WireCode::kBadArgument);
    EXPECT_NE(r->error.message.find("sample 417"), std::string::npos) << r->error.message;
  }
  // A payload that does not match the header.
  ASSERT_TRUE(c->Send("say", {{"rate", 8000}, {"channels", 2}, {"format", "f32"}, {"frames", 10}}, F32({0.1f})).ok());
  ExpectError(*c, WireCode::kBadArgument);
  ExpectAlive(*c);
}

TEST_F(BadInputTest, SampleRateLibsamplerateCannotConvert) {
  auto c = Connect();
  std::vector<float> pcm(100, 0.1f);
  ASSERT_TRUE(c->Send("say", {{"rate", 10}, {"channels", 1}, {"format", "f32"}, {"frames", 100}}, F32(pcm)).ok());
  auto r = c->Receive();
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->ok);
  EXPECT_EQ(r->error.code, WireCode::kBadArgument);
  EXPECT_NE(r->error.message.find("rate"), std::string::npos) << r->error.message;
  ExpectAlive(*c);
}

TEST_F(BadInputTest, ClientThatNeverSpeaks) {
  auto c = Connect();  // reads the greeting, then says nothing
  ExpectError(*c, WireCode::kTimeout);
  ExpectClosed(*c);
}

TEST_F(BadInputTest, ClientThatDisconnectsMidMessage) {
  {
    auto c = Connect();
    const std::string frame = protocol::EncodeRequest(
        "say", {{"rate", 8000}, {"channels", 1}, {"format", "f32"}, {"frames", 1000}}, std::nullopt,
        F32(std::vector<float>(1000, 0.2f)));
    ASSERT_TRUE(c->SendRaw(frame.substr(0, frame.size() / 2)).ok());
  }  // closed mid-frame
  {
    auto c = Connect();
    ASSERT_TRUE(c->SendRaw(Prefix(30, 0).substr(0, 5)).ok());  // mid-prefix
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
}

}  // namespace
}  // namespace sail::testing
