// Replays the fuzz corpus (tests/fuzz/corpus/protocol) through the fuzz entry
// point in the normal (gcc, ASan) suite: every seed must run without a crash,
// a leak or a sanitizer report.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <cstdio>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

TEST(ProtocolFuzzCorpusTest, EverySeedRuns) {
  const char* src = std::getenv("SAIL_SOURCE_DIR");
  ASSERT_NE(src, nullptr);
  const std::filesystem::path dir = std::filesystem::path(src) / "tests/fuzz/corpus/protocol";
  size_t n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    std::string bytes;
    std::FILE* f = std::fopen(entry.path().c_str(), "rb");
    ASSERT_NE(f, nullptr) << entry.path();
    char buf[4096];
    for (size_t got; (got = std::fread(buf, 1, sizeof buf, f)) > 0;) bytes.append(buf, got);
    std::fclose(f);
    EXPECT_EQ(LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()), 0)
        << entry.path();
    ++n;
  }
  EXPECT_GE(n, 10u) << "the corpus should hold the seed frames";
}
