#include "util/hash.h"

#include <vector>

#include <gtest/gtest.h>

namespace sail {
namespace {

TEST(HashTest, IncrementalEqualsOneShot) {
  std::vector<float> v{1.f, 2.f, 3.f, 4.f};
  Hasher a;
  a.UpdateF32(v);
  Hasher b;
  b.UpdateF32(std::span<const float>(v).first(2));
  b.UpdateF32(std::span<const float>(v).subspan(2));
  EXPECT_EQ(a.Digest(), b.Digest());
  EXPECT_EQ(a.Digest(), Checksum64(v.data(), v.size() * sizeof(float)));
}

TEST(HashTest, SensitiveToOrderAndValue) {
  Hasher a, b, c;
  a.UpdateU64(1); a.UpdateU64(2);
  b.UpdateU64(2); b.UpdateU64(1);
  c.UpdateU64(1); c.UpdateU64(3);
  EXPECT_NE(a.Digest(), b.Digest());
  EXPECT_NE(a.Digest(), c.Digest());
}

TEST(HashTest, HexIsSixteenDigits) {
  EXPECT_EQ(HexU64(0xabcULL), "0000000000000abc");
}

}  // namespace
}  // namespace sail
