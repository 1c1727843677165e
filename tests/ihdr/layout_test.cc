// The internal-node record layouts (docs/ihdr.md "Storage formats"): format
// version 4 keeps what a Learn updates for one cluster slot in one page, and
// answers exactly as version 3 does; version-3 trees still open and keep their
// layout. The page probe below is also the measurement that drove the layout
// (docs/storage.md §8c): it counts, per Learn, the file pages of
// internal.arena whose bytes changed, i.e. what a page-diffing snapshot writes.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/model_config.h"
#include "engine/ihdr/open_regressor.h"
#include "tests/ihdr/test_util.h"

namespace sail::engine::ihdr {
namespace {

using testing::Clustered;
using testing::HashOf;
using testing::RandomVector;
using testing::Stream;
using testing::TempDir;

constexpr size_t kPageBytes = 4096;

std::unique_ptr<Regressor> Make(RegressorShape shape, IhdrParams p, const std::string& dir, uint32_t version) {
  return testing::OpenForTest(RegressorKind::kIhdr, shape, p, dir, version);
}

std::string ReadFile(const std::string& path) {
  std::string out;
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return out;
  char buf[1 << 16];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  std::fclose(f);
  return out;
}

uint32_t U32At(const std::string& b, size_t at) {
  uint32_t v = 0;
  std::memcpy(&v, b.data() + at, 4);
  return v;
}


// The agent's level-1 shape (540-d contexts, q = 6) with a smaller output.
constexpr RegressorShape kShape{540, 24, 8};

IhdrParams AgentLike(uint32_t sw_live) {
  IhdrParams p;
  p.delta_x = 1.5f;
  p.sw_live = sw_live;
  return p;
}

// Same samples in the same order: every Learn and every Retrieve of a
// version-4 tree answers exactly (bit for bit) as the version-3 tree does, so
// the layout change leaves the agent's behaviour unchanged. Both factor modes
// (sw_live 0 and 1: the latter reads every count at every count change).
TEST(IhdrLayoutTest, Version4AnswersExactlyAsVersion3) {
  for (uint32_t sw_live : {0u, 1u}) {
    SCOPED_TRACE(sw_live);
    const Stream s = Clustered(21 + sw_live, 3000, kShape.x_dim, kShape.y_dim, 120, 0.05f);
    const Stream q = Clustered(99, 400, kShape.x_dim, kShape.y_dim, 120, 0.3f);
    auto v3 = Make(kShape, AgentLike(sw_live), "", 3);
    auto v4 = Make(kShape, AgentLike(sw_live), "", 4);
    // Version 5 adds the temporal chain, which changes no Learn (only the
    // temporal candidates Retrieve reads).
    auto v5 = Make(kShape, AgentLike(sw_live), "", 5);
    ASSERT_NE(v3, nullptr);
    ASSERT_NE(v4, nullptr);
    ASSERT_NE(v5, nullptr);
    int updates = 0;
    for (size_t i = 0; i < s.x.size(); ++i) {
      auto a = v3->Learn(s.x[i], s.y[i]);
      auto b = v4->Learn(s.x[i], s.y[i]);
      auto c = v5->Learn(s.x[i], s.y[i]);
      ASSERT_TRUE(a.ok() && b.ok() && c.ok());
      ASSERT_EQ(a->prototype, b->prototype) << i;
      ASSERT_EQ(a->created, b->created) << i;
      ASSERT_EQ(a->distance, b->distance) << i;
      ASSERT_EQ(b->prototype, c->prototype) << i;
      ASSERT_EQ(b->created, c->created) << i;
      ASSERT_EQ(b->distance, c->distance) << i;
      updates += a->created ? 0 : 1;
    }
    EXPECT_GT(updates, 300);  // the stream exercises the update path (404 and more)
    const TreeStats ta = v3->Stats(), tb = v4->Stats();
    EXPECT_EQ(ta.nodes, tb.nodes);
    EXPECT_EQ(ta.depth, tb.depth);
    EXPECT_GT(ta.depth, 3u);
    for (size_t i = 0; i < q.x.size(); ++i) {
      const Retrieval a = v3->Retrieve(q.x[i]), b = v4->Retrieve(q.x[i]);
      ASSERT_EQ(a.prototype, b.prototype) << i;
      ASSERT_EQ(a.distance, b.distance) << i;
    }
    // The layouts differ, so do the state hashes; each is deterministic.
    EXPECT_NE(HashOf(*v3), HashOf(*v4));
  }
}

// A new memory is version 5 unless asked otherwise; versions other than 3,
// 4 and 5 cannot be written.
TEST(IhdrLayoutTest, WritesVersion5AndRefusesOtherVersions) {
  TempDir tmp;
  auto r = Make(kShape, AgentLike(0), tmp.sub("m"), 0);
  ASSERT_NE(r, nullptr);
  ASSERT_TRUE(r->Flush().ok());
  for (const char* f : {"internal.arena", "leaves.arena", "prototypes.arena", "owners.arena"}) {
    const std::string h = ReadFile(tmp.sub("m") + "/" + f);
    ASSERT_GE(h.size(), 4096u);
    EXPECT_EQ(U32At(h, 8), 5u) << f;   // format_version
    EXPECT_EQ(U32At(h, 12), 5u) << f;  // oldest_readable
  }
  // Version 4's record (also version 5's) is a page multiple at this shape (page-aligned records).
  EXPECT_EQ(U32At(ReadFile(tmp.sub("m") + "/internal.arena"), 20) % kPageBytes, 0u);
  for (uint32_t bad : {1u, 2u, 6u}) {
    RegressorOptions o;
    o.shape = kShape;
    o.format_version = bad;
    EXPECT_EQ(OpenRegressor(o).status().code(), StatusCode::kInvalidArgument) << bad;
  }
}

// A version-3 model still opens (its records keep version 3's layout, and its
// files stay labelled version 3 after more learning and a flush), gives the
// state it was closed with, and continues exactly as a tree never closed.
TEST(IhdrLayoutTest, Version3ModelStillOpensAndKeepsItsLayout) {
  TempDir tmp;
  const std::string dir = tmp.sub("v3");
  const Stream s = Clustered(5, 2400, kShape.x_dim, kShape.y_dim, 100, 0.05f);
  auto ref = Make(kShape, AgentLike(0), "", 3);
  ASSERT_NE(ref, nullptr);
  uint64_t closed_hash = 0;
  {
    auto r = Make(kShape, AgentLike(0), dir, 3);
    ASSERT_NE(r, nullptr);
    for (size_t i = 0; i < 1200; ++i) {
      ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
      ASSERT_TRUE(ref->Learn(s.x[i], s.y[i]).ok());
    }
    closed_hash = HashOf(*r);
    ASSERT_TRUE(r->Flush().ok());
  }
  auto r = testing::Reopen(dir);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(HashOf(**r), closed_hash);
  for (size_t i = 1200; i < s.x.size(); ++i) {
    auto a = (*r)->Learn(s.x[i], s.y[i]);
    auto b = ref->Learn(s.x[i], s.y[i]);
    ASSERT_TRUE(a.ok() && b.ok());
    ASSERT_EQ(a->prototype, b->prototype) << i;
  }
  EXPECT_EQ(HashOf(**r), HashOf(*ref));
  ASSERT_TRUE((*r)->Flush().ok());
  for (const char* f : {"internal.arena", "leaves.arena", "prototypes.arena"}) {
    EXPECT_EQ(U32At(ReadFile(dir + "/" + f), 8), 3u) << f;
  }
  FILE* owners = std::fopen((dir + "/owners.arena").c_str(), "rb");  // version 4 only
  EXPECT_EQ(owners, nullptr);
  if (owners != nullptr) std::fclose(owners);
}

// The probe. For `learns` Learn calls on a flushed file-backed tree, the file
// pages (header page excluded: it is rewritten at every flush) of each of
// `files` whose bytes changed, and for internal.arena the node records that
// changed.
struct Probe {
  uint64_t pages = 0, records = 0;
  std::map<uint64_t, uint64_t> pages_per_record;  // pages a changed record spans -> records
};
std::vector<Probe> RunProbe(Regressor& r, const std::string& dir, const std::vector<std::string>& files,
                            const Stream& s, size_t from, size_t learns) {
  std::vector<Probe> out(files.size());
  EXPECT_TRUE(r.Flush().ok());
  std::vector<std::string> before;
  for (const std::string& f : files) before.push_back(ReadFile(dir + "/" + f));
  for (size_t i = from; i < from + learns; ++i) {
    EXPECT_TRUE(r.Learn(s.x[i], s.y[i]).ok());
    EXPECT_TRUE(r.Flush().ok());
    for (size_t k = 0; k < files.size(); ++k) {
      std::string after = ReadFile(dir + "/" + files[k]);
      if (after.size() < kPageBytes) continue;  // no such file in this version
      const uint32_t stride = U32At(after, 20);
      std::set<uint64_t> pages;
      std::map<uint64_t, std::set<uint64_t>> rec_pages;
      for (size_t at = kPageBytes; at < after.size(); ++at) {
        const char old = at < before[k].size() ? before[k][at] : 0;  // growth is zero-filled
        if (old == after[at]) continue;
        pages.insert(at / kPageBytes);
        rec_pages[(at - kPageBytes) / stride].insert(at / kPageBytes);
      }
      out[k].pages += pages.size();
      out[k].records += rec_pages.size();
      for (const auto& [rec, ps] : rec_pages) ++out[k].pages_per_record[ps.size()];
      before[k] = std::move(after);
    }
  }
  return out;
}

// Goal: a Learn writes one page per node of its path (the slot's block), where
// version 3 wrote 4–5 (header n, count, the x-mean row, which straddles pages,
// the y-mean row, the live projected statistics); and a re-homed prototype
// costs 4 bytes of owners.arena, not a page of its record. Both layouts learn
// the same stream (so the same nodes and prototypes change); the version-3
// figures show that the probe sees the difference.
TEST(IhdrLayoutTest, ALearnWritesAboutOnePagePerNodeOfItsPath) {
  TempDir tmp;
  const Stream s = Clustered(8, 2300, kShape.x_dim, kShape.y_dim, 150, 0.05f);
  const std::vector<std::string> files = {"internal.arena", "prototypes.arena", "owners.arena"};
  std::vector<Probe> probe[2];
  for (uint32_t v : {3u, 4u}) {
    const std::string dir = tmp.sub(v == 3 ? "v3" : "v4");
    auto r = Make(kShape, AgentLike(0), dir, v);
    ASSERT_NE(r, nullptr);
    for (size_t i = 0; i < 2000; ++i) ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
    probe[v - 3] = RunProbe(*r, dir, files, s, 2000, 150);
  }
  for (uint32_t v : {3u, 4u}) {
    const Probe& p = probe[v - 3][0];
    std::string hist;
    for (const auto& [k, c] : p.pages_per_record) {
      char b[48];
      std::snprintf(b, sizeof b, " %llu:%llu", static_cast<unsigned long long>(k), static_cast<unsigned long long>(c));
      hist.append(b);
    }
    std::printf("version %u: 150 learns changed %llu node records, %llu pages (%.2f per record); "
                "pages per changed record:%s; prototypes.arena %llu pages, owners.arena %llu\n",
                v, static_cast<unsigned long long>(p.records), static_cast<unsigned long long>(p.pages),
                p.records ? double(p.pages) / double(p.records) : 0.0, hist.c_str(),
                static_cast<unsigned long long>(probe[v - 3][1].pages),
                static_cast<unsigned long long>(probe[v - 3][2].pages));
  }
  const Probe& n3 = probe[0][0];
  const Probe& n4 = probe[1][0];
  ASSERT_GT(n4.records, 150u);
  // Same stream, same answers (IhdrLayoutTest.Version4AnswersExactlyAsVersion3):
  // the same node records change.
  EXPECT_EQ(n3.records, n4.records);
  // Version 4: about one page per changed record (refits and spawns rewrite
  // whole records, rarely).
  EXPECT_LE(double(n4.pages), 1.3 * double(n4.records));
  // Version 3: several.
  EXPECT_GE(double(n3.pages), 2.5 * double(n3.records));
  // Prototype records: version 4 writes only those whose x̄/ȳ changed or that
  // are new; the leaf moves of re-homing go to owners.arena.
  EXPECT_EQ(probe[0][2].pages, 0u);  // version 3 has no owners.arena
  EXPECT_LT(probe[1][1].pages + probe[1][2].pages, probe[0][1].pages);
}

}  // namespace
}  // namespace sail::engine::ihdr
