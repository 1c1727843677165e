#include "storage/idempotency.h"

#include <gtest/gtest.h>

#include <string>

#include "tests/storage/test_util.h"

namespace sail::storage {
namespace {

// (Built with += : GCC 12 warns falsely on "literal" + std::to_string().)
std::string K(const char* prefix, size_t i) {
  std::string s(prefix);
  s += std::to_string(i);
  return s;
}

TEST(IdempotencyStoreTest, RecordLookupKeepsTheOriginalAck) {
  IdempotencyStore s;
  EXPECT_FALSE(s.Lookup("a").has_value());
  EXPECT_TRUE(s.Record("a", {1, 100}));
  EXPECT_FALSE(s.Record("a", {2, 200}));  // a re-send does not overwrite
  ASSERT_TRUE(s.Lookup("a").has_value());
  EXPECT_EQ(*s.Lookup("a"), (InputAck{1, 100}));
  EXPECT_FALSE(s.Record("", {3, 300}));  // no key: nothing remembered
  EXPECT_EQ(s.size(), 1u);
}

TEST(IdempotencyStoreTest, RemembersAtLeastTenThousandAndEvictsOldestFirst) {
  IdempotencyStore s;  // default capacity
  ASSERT_GE(s.capacity(), 10000u);
  const size_t n = s.capacity() + 500;
  for (size_t i = 0; i < n; ++i) ASSERT_TRUE(s.Record(K("k", i), {i + 1, static_cast<int64_t>(i)}));
  EXPECT_EQ(s.size(), s.capacity());
  for (size_t i = 0; i < 500; ++i) EXPECT_FALSE(s.Lookup(K("k", i)).has_value()) << i;
  for (size_t i = n - 10000; i < n; ++i) ASSERT_TRUE(s.Lookup(K("k", i)).has_value()) << i;
}

TEST(IdempotencyStoreTest, EncodeDecodeRoundTripAndRebuild) {
  IdempotencyStore a(100);
  for (int i = 0; i < 150; ++i) a.Record(K("id-", i), {static_cast<uint64_t>(i + 1), i * 7});
  const std::string enc = a.Encode();
  IdempotencyStore b(100);
  ASSERT_SAIL_OK(b.Decode(enc));
  EXPECT_EQ(b.Encode(), enc);
  EXPECT_EQ(*b.Lookup("id-149"), (InputAck{150, 149 * 7}));
  EXPECT_FALSE(b.Lookup("id-49").has_value());
  // Replay after the snapshot continues the same window (what the daemon does on restart).
  a.Record("id-150", {151, 1});
  b.Record("id-150", {151, 1});
  EXPECT_EQ(a.Encode(), b.Encode());
  // A smaller capacity keeps the newest.
  IdempotencyStore c(10);
  ASSERT_SAIL_OK(c.Decode(enc));
  EXPECT_EQ(c.size(), 10u);
  EXPECT_TRUE(c.Lookup("id-149").has_value());
  EXPECT_FALSE(c.Lookup("id-139").has_value());
}

TEST(IdempotencyStoreTest, DecodeRejectsDamage) {
  IdempotencyStore a;
  a.Record("x", {1, 2});
  a.Record("y", {2, 3});
  const std::string enc = a.Encode();
  for (size_t i = 0; i < enc.size(); ++i) {
    std::string bad = enc;
    bad[i] ^= 0x10;
    IdempotencyStore b;
    b.Record("keep", {9, 9});
    Status s = b.Decode(bad);
    EXPECT_FALSE(s.ok()) << "byte " << i;
    EXPECT_TRUE(b.Lookup("keep").has_value());  // unchanged on failure
  }
  IdempotencyStore b;
  EXPECT_EQ(b.Decode(enc.substr(0, 10)).code(), StatusCode::kCorruption);
}

}  // namespace
}  // namespace sail::storage
