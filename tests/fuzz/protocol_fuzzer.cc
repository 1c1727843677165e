// libFuzzer target: the frame decoder and the request/reply/greeting parsers,
// fed arbitrary bytes split at arbitrary points. Built by the separate clang
// build (tests/fuzz/CMakeLists.txt, SAIL_BUILD_FUZZ=ON); the same entry point
// replays tests/fuzz/corpus/protocol in the normal suite (fuzz_corpus_test).
#include <cstddef>
#include <cstdint>
#include <string>

#include "protocol/frame.h"
#include "protocol/message.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace sail::protocol;
  if (size == 0) return 0;
  // The first byte picks the chunk size, so splits are explored too.
  const size_t chunk = 1 + data[0] % 61;
  const char* p = reinterpret_cast<const char*>(data + 1);
  const size_t n = size - 1;
  FrameDecoder requests;                                     // the daemon's caps
  FrameDecoder replies({kMaxReplyHeader, kMaxReplyPayload});  // the client's caps
  for (size_t off = 0; off < n; off += chunk) {
    const size_t len = off + chunk < n ? chunk : n - off;
    requests.Append(p + off, len);
    replies.Append(p + off, len);
    WireError e;
    while (auto f = requests.Next(&e)) {
      std::optional<uint64_t> seq;
      auto r = ParseRequest(*f, &e, &seq);
      if (r) {
        // A valid request must survive a re-encode.
        (void)EncodeRequest(r->spec->name, r->args, r->seq, r->payload);
      } else {
        (void)EncodeError(seq, e);
      }
      (void)ParseGreeting(f->header, &e);
    }
    while (auto f = replies.Next(&e)) (void)ParseReply(std::move(*f), &e);
  }
  // The whole input as one JSON header, too.
  WireError e;
  std::optional<uint64_t> seq;
  (void)ParseRequest(Frame{std::string(p, n), {}}, &e, &seq);
  return 0;
}
