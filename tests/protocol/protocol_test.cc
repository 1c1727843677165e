// Framing, message parsing, the command table and the wire error mapping.
#include <gtest/gtest.h>

#include <string>

#include "protocol/commands.h"
#include "protocol/frame.h"
#include "protocol/message.h"
#include "protocol/wire_error.h"

namespace sail::protocol {
namespace {

using nlohmann::json;

std::string Prefix(uint32_t h, uint32_t p) {
  std::string s(8, '\0');
  for (int i = 0; i < 4; ++i) {
    s[static_cast<size_t>(i)] = static_cast<char>((h >> (8 * i)) & 0xff);
    s[static_cast<size_t>(4 + i)] = static_cast<char>((p >> (8 * i)) & 0xff);
  }
  return s;
}

TEST(FrameTest, RoundTripByteByByte) {
  const std::string payload("\x00\x01\xff\x7f binary", 12);
  const std::string bytes = EncodeFrame("{\"cmd\":\"ping\"}", payload) + EncodeFrame("{}");
  FrameDecoder d;
  std::vector<Frame> frames;
  for (char c : bytes) {
    d.Append(&c, 1);
    WireError e;
    while (auto f = d.Next(&e)) frames.push_back(std::move(*f));
    ASSERT_FALSE(d.failed());
  }
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].header, "{\"cmd\":\"ping\"}");
  EXPECT_EQ(frames[0].payload, payload);
  EXPECT_EQ(frames[1].header, "{}");
  EXPECT_TRUE(frames[1].payload.empty());
  EXPECT_FALSE(d.mid_frame());
}

TEST(FrameTest, OversizedHeaderIsRejectedOnThePrefix) {
  FrameDecoder d;
  const std::string p = Prefix(kMaxRequestHeader + 1, 0);
  d.Append(p.data(), p.size());
  WireError e;
  EXPECT_FALSE(d.Next(&e));
  EXPECT_TRUE(d.failed());
  EXPECT_EQ(e.code, WireCode::kBadFrame);
  EXPECT_NE(e.message.find("exceeds the cap"), std::string::npos);
}

TEST(FrameTest, OversizedPayloadIsRejected) {
  FrameDecoder d;
  const std::string p = Prefix(2, kMaxRequestPayload + 1);
  d.Append(p.data(), p.size());
  WireError e;
  EXPECT_FALSE(d.Next(&e));
  EXPECT_TRUE(d.failed());
  EXPECT_EQ(e.code, WireCode::kBadFrame);
}

TEST(FrameTest, EmptyHeaderIsRejected) {
  FrameDecoder d;
  const std::string p = Prefix(0, 0);
  d.Append(p.data(), p.size());
  WireError e;
  EXPECT_FALSE(d.Next(&e));
  EXPECT_TRUE(d.failed());
}

TEST(FrameTest, PrefixWithoutBodyWaits) {
  FrameDecoder d;
  const std::string p = Prefix(100, 0);
  d.Append(p.data(), p.size());
  WireError e;
  EXPECT_FALSE(d.Next(&e));
  EXPECT_FALSE(d.failed());
  EXPECT_TRUE(d.mid_frame());
}

std::optional<Request> Parse(const std::string& header, WireError* e, std::string payload = {}) {
  std::optional<uint64_t> seq;
  return ParseRequest(Frame{header, std::move(payload)}, e, &seq);
}

TEST(MessageTest, ParsesAValidRequest) {
  WireError e;
  auto r = Parse(R"({"cmd":"impose","args":{"action":2,"ticks":10,"id":"k"},"seq":7})", &e);
  ASSERT_TRUE(r) << e.message;
  EXPECT_EQ(r->spec->name, "impose");
  EXPECT_EQ(r->seq, 7u);
  EXPECT_EQ(r->args["ticks"], 10);
}

TEST(MessageTest, Errors) {
  struct Case {
    const char* header;
    WireCode code;
  } cases[] = {
      {"{not json", WireCode::kBadJson},
      {"[1,2]", WireCode::kBadRequest},
      {R"({"args":{}})", WireCode::kBadRequest},
      {R"({"cmd":5})", WireCode::kBadRequest},
      {R"({"cmd":"ping","extra":1})", WireCode::kBadRequest},
      {R"({"cmd":"ping","seq":-1})", WireCode::kBadRequest},
      {R"({"cmd":"launch"})", WireCode::kUnknownCommand},
      {R"({"cmd":"impose","args":{"action":"two"}})", WireCode::kBadArgument},
      {R"({"cmd":"impose","args":{"action":2.5}})", WireCode::kBadArgument},
      {R"({"cmd":"impose","args":{}})", WireCode::kBadArgument},
      {R"({"cmd":"impose","args":{"action":1,"color":"red"}})", WireCode::kBadArgument},
      {R"({"cmd":"impose","args":{"action":17}})", WireCode::kOutOfRange},
      {R"({"cmd":"impose","args":{"action":-1}})", WireCode::kOutOfRange},
      {R"({"cmd":"impose","args":{"action":18446744073709551615}})", WireCode::kOutOfRange},
      {R"({"cmd":"reward","args":{"value":2}})", WireCode::kOutOfRange},
      {R"({"cmd":"silence","args":{"seconds":-1}})", WireCode::kOutOfRange},
      {R"({"cmd":"silence","args":{"seconds":"1"}})", WireCode::kBadArgument},
      {R"({"cmd":"freeze","args":{"id":""}})", WireCode::kOutOfRange},
      {R"({"cmd":"status","args":[]})", WireCode::kBadArgument},
      {R"({"cmd":"say","args":{"rate":8000,"channels":1,"format":"f32","frames":1}})", WireCode::kBadArgument},
  };
  for (const auto& c : cases) {
    WireError e;
    EXPECT_FALSE(Parse(c.header, &e)) << c.header;
    EXPECT_EQ(e.code, c.code) << c.header << " -> " << WireCodeName(e.code) << ": " << e.message;
    // Parsed from text, non-negative integers are unsigned: ranges must hold too.
  }
  for (const char* h : {R"({"cmd":"impose","args":{"action":1,"ticks":0}})",
                        R"({"cmd":"plot","args":{"width":10}})"}) {
    WireError e;
    EXPECT_FALSE(Parse(h, &e)) << h;
    EXPECT_EQ(e.code, WireCode::kOutOfRange) << h;
  }
  for (const auto& c : cases) {
    WireError e;
    EXPECT_FALSE(Parse(c.header, &e)) << c.header;
    EXPECT_EQ(e.code, c.code) << c.header << " -> " << WireCodeName(e.code) << ": " << e.message;
    EXPECT_FALSE(e.message.empty());
  }
}

TEST(MessageTest, ErrorMessagesNameTheProblem) {
  WireError e;
  Parse(R"({"cmd":"impose","args":{"action":"two"}})", &e);
  EXPECT_EQ(e.message, "impose: argument 'action' must be an integer, got string");
  Parse(R"({"cmd":"launch"})", &e);
  EXPECT_EQ(e.message, "unknown command \"launch\"");
}

TEST(MessageTest, PayloadOnlyWhereAllowed) {
  WireError e;
  EXPECT_FALSE(Parse(R"({"cmd":"ping"})", &e, "xx"));
  EXPECT_EQ(e.code, WireCode::kBadArgument);
  EXPECT_TRUE(Parse(R"({"cmd":"say","args":{"rate":8000,"channels":1,"format":"s16","frames":1}})", &e, "xx"));
}

TEST(MessageTest, DeepNestingIsRejected) {
  std::string deep = "{\"cmd\":\"ping\",\"args\":";
  for (int i = 0; i < 100000; ++i) deep += "[";
  WireError e;
  EXPECT_FALSE(Parse(deep, &e));
  EXPECT_EQ(e.code, WireCode::kBadJson);
}

TEST(MessageTest, SeqIsEchoedOnErrors) {
  std::optional<uint64_t> seq;
  WireError e;
  EXPECT_FALSE(ParseRequest(Frame{R"({"cmd":"nope","seq":42})", ""}, &e, &seq));
  EXPECT_EQ(seq, 42u);
}

TEST(MessageTest, ReplyRoundTrip) {
  FrameDecoder d({kMaxReplyHeader, kMaxReplyPayload});
  const std::string bytes = EncodeOk(3, {{"tick", 5}}, "PNG") + EncodeError(std::nullopt, {WireCode::kBusy, "full"}) +
                            EncodeEvent("tick", {{"tick", 9}});
  d.Append(bytes.data(), bytes.size());
  WireError e;
  auto f1 = d.Next(&e);
  auto r1 = ParseReply(std::move(*f1), &e);
  ASSERT_TRUE(r1);
  EXPECT_TRUE(r1->ok);
  EXPECT_EQ(r1->seq, 3u);
  EXPECT_EQ(r1->result["tick"], 5);
  EXPECT_EQ(r1->payload, "PNG");
  auto r2 = ParseReply(std::move(*d.Next(&e)), &e);
  ASSERT_TRUE(r2);
  EXPECT_FALSE(r2->ok);
  EXPECT_EQ(r2->error.code, WireCode::kBusy);
  auto r3 = ParseReply(std::move(*d.Next(&e)), &e);
  ASSERT_TRUE(r3);
  EXPECT_TRUE(r3->is_event);
  EXPECT_EQ(r3->event, "tick");
}

TEST(MessageTest, GreetingVersionIsChecked) {
  Greeting g{kProtocolVersion, "0.1.0", "stepped", 4, false};
  FrameDecoder d;
  const std::string bytes = EncodeGreeting(g);
  d.Append(bytes.data(), bytes.size());
  WireError e;
  auto f = d.Next(&e);
  ASSERT_TRUE(f);
  auto parsed = ParseGreeting(f->header, &e);
  ASSERT_TRUE(parsed);
  EXPECT_EQ(parsed->clock, "stepped");
  EXPECT_EQ(parsed->effectors, 4);
  json other = {{"greeting", "saild"}, {"protocol", kProtocolVersion + 1}};
  EXPECT_FALSE(ParseGreeting(other.dump(), &e));
  EXPECT_EQ(e.code, WireCode::kUnsupported);
  EXPECT_FALSE(ParseGreeting(R"({"greeting":5,"protocol":"x"})", &e));
}

TEST(CommandTableTest, SortedUniqueAndFindable) {
  EXPECT_TRUE(CommandTableIsSorted());
  for (const auto& c : CommandTable()) {
    EXPECT_EQ(FindCommand(c.name), &c);
    if (c.learning) {
      bool has_id = false;
      for (const auto& a : c.args) has_id |= a.name == "id";
      EXPECT_TRUE(has_id) << c.name << " is a learning input without an idempotency key";
    }
  }
  EXPECT_EQ(FindCommand("nope"), nullptr);
  for (const char* name : {"status", "say", "silence", "impose", "reward", "freeze", "unfreeze", "watch", "plot",
                           "arm", "snapshot.create", "snapshot.list", "snapshot.show", "snapshot.rollback",
                           "snapshot.verify"}) {
    EXPECT_NE(FindCommand(name), nullptr) << name;
  }
}

TEST(WireErrorTest, EveryStatusCodeMapsToANamedWireCode) {
  const std::pair<Status, WireCode> cases[] = {
      {Status::InvalidArgument("a"), WireCode::kBadArgument},
      {Status::NotFound("b"), WireCode::kNotFound},
      {Status::Corruption("c"), WireCode::kCorruption},
      {Status::IOError("d"), WireCode::kIOError},
      {Status::NoSpace("e"), WireCode::kNoSpace},
      {Status::Unsupported("f"), WireCode::kUnsupported},
      {Status::FailedPrecondition("g"), WireCode::kFailedPrecondition},
      {Status::OutOfRange("h"), WireCode::kOutOfRange},
      {Status::Internal("i"), WireCode::kInternal},
  };
  for (const auto& [status, code] : cases) {
    const WireError e = ToWireError(status);
    EXPECT_EQ(e.code, code);
    EXPECT_EQ(e.message, status.message());
    EXPECT_EQ(WireCodeFromName(WireCodeName(code)), code);
  }
}

}  // namespace
}  // namespace sail::protocol
