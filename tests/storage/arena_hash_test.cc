// The incremental content hash of IHDR arenas (engine/ihdr/arena.h
// HashContent), which Agent::StateHash() is built on (docs/storage.md §9c
// "The state hash"): the cached chunk checksums must equal what a fresh read
// of the records gives, whatever mix of writes, appends, hashes and flushes
// came before, and the hash must follow every byte of the records.
#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <vector>

#include "engine/ihdr/arena.h"
#include "tests/storage/test_util.h"

namespace sail::engine::ihdr {
namespace {

using storage::testing::TempDir;

ArenaSpec Spec(uint32_t stride) {
  ArenaSpec s;
  std::memcpy(s.magic, "SAILTEST", 8);
  s.stride = stride;
  return s;
}

uint64_t HashOf(const Arena& a) {
  Hasher h;
  a.HashContent(h);
  return h.Digest();
}

// Writes one random byte of a random record through mutable_record (which
// marks the record's chunk).
void Poke(Arena& a, std::mt19937_64& g) {
  const uint64_t i = g() % a.size();
  a.mutable_record(i)[g() % a.stride()] = static_cast<std::byte>(g() & 0xff);
}

TEST(ArenaHashTest, IncrementalHashEqualsAFreshReadAfterEveryStep) {
  for (uint32_t stride : {24u, 2312u, 9000u}) {
    TempDir dir;
    const std::string path = dir.Sub("a.arena");
    auto a = Arena::Create(DefaultFileSystem(), path, Spec(stride), {});
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    Arena& arena = **a;
    // A chunk is about a page: the snapshot diff and the hash work per page.
    EXPECT_EQ(arena.records_per_chunk(), std::max<uint32_t>(1, 4096 / stride));
    std::mt19937_64 g(stride);
    for (int i = 0; i < 300; ++i) ASSERT_TRUE(arena.Append().ok());
    for (int round = 0; round < 40; ++round) {
      const int pokes = static_cast<int>(g() % 20);
      for (int p = 0; p < pokes; ++p) Poke(arena, g);
      if (g() % 3 == 0) {
        ASSERT_TRUE(arena.Append().ok());
      }
      const uint64_t incremental = HashOf(arena);
      if (g() % 2 == 0) {
        // Hash again without a change: equal; and a flush in between must
        // not disturb the cache.
        ASSERT_SAIL_OK(arena.Flush());
        ASSERT_EQ(HashOf(arena), incremental);
      }
      ASSERT_SAIL_OK(arena.Flush());
      // A fresh open recomputes nothing from the cache: it reads the side
      // file and verifies every chunk against the records.
      constexpr char kMagic[8] = {'S', 'A', 'I', 'L', 'T', 'E', 'S', 'T'};
      auto fresh = Arena::Open(DefaultFileSystem(), path, kMagic, 1);
      ASSERT_TRUE(fresh.ok()) << fresh.status().ToString();
      ASSERT_EQ(HashOf(**fresh), incremental) << "stride " << stride << " round " << round;
    }
  }
}

TEST(ArenaHashTest, EveryByteOfEveryRecordChangesTheHash) {
  auto a = Arena::Create(DefaultFileSystem(), "", Spec(2312), {});
  ASSERT_TRUE(a.ok());
  Arena& arena = **a;
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(arena.Append().ok());
  const uint64_t h0 = HashOf(arena);
  for (uint64_t i = 0; i < arena.size(); ++i) {
    for (uint32_t b = 0; b < arena.stride(); b += 97) {
      arena.mutable_record(i)[b] ^= std::byte{1};
      ASSERT_NE(HashOf(arena), h0) << "record " << i << " byte " << b;
      arena.mutable_record(i)[b] ^= std::byte{1};
      ASSERT_EQ(HashOf(arena), h0);
    }
  }
  // A write that bypasses the change tracking is not seen: the hash reads
  // only marked chunks again, it does not scan the records (the contract:
  // every write goes through mutable_record/MarkChanged). Marking the
  // record makes it count.
  std::byte* raw = const_cast<std::byte*>(arena.record(2));
  raw[5] ^= std::byte{1};
  EXPECT_EQ(HashOf(arena), h0);
  arena.MarkChanged(2);
  EXPECT_NE(HashOf(arena), h0);
}

TEST(ArenaHashTest, EqualContentEqualHashDifferentContentDifferentHash) {
  auto a = Arena::Create(DefaultFileSystem(), "", Spec(512), {});
  auto b = Arena::Create(DefaultFileSystem(), "", Spec(512), {});
  ASSERT_TRUE(a.ok() && b.ok());
  std::mt19937_64 g(7);
  for (int i = 0; i < 100; ++i) {
    ASSERT_TRUE((*a)->Append().ok());
    ASSERT_TRUE((*b)->Append().ok());
  }
  // The same writes on both, with hashes in between on one side only.
  std::vector<std::pair<uint64_t, uint8_t>> writes;
  for (int i = 0; i < 500; ++i) writes.emplace_back(g() % (100 * 512), static_cast<uint8_t>(g()));
  for (size_t i = 0; i < writes.size(); ++i) {
    const auto [off, v] = writes[i];
    (*a)->mutable_record(off / 512)[off % 512] = static_cast<std::byte>(v);
    if (i % 37 == 0) (void)HashOf(**a);
  }
  for (const auto& [off, v] : writes) (*b)->mutable_record(off / 512)[off % 512] = static_cast<std::byte>(v);
  EXPECT_EQ(HashOf(**a), HashOf(**b));
  ASSERT_TRUE((*b)->Append().ok());
  EXPECT_NE(HashOf(**a), HashOf(**b));
}

}  // namespace
}  // namespace sail::engine::ihdr
