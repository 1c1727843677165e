#include "storage/journal.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <random>
#include <string>
#include <vector>

#include "storage/coding.h"
#include "tests/storage/test_util.h"
#include "util/hash.h"

namespace sail::storage {
namespace {

using testing::Bytes;
using testing::Child;
using testing::TempDir;

std::string Key(uint64_t i) { return "key-" + std::to_string(i); }
std::string Payload(uint64_t i) { return Bytes(i, 10 + (i * 37) % 300); }
uint8_t Type(uint64_t i) { return static_cast<uint8_t>(1 + i % 6); }

std::vector<JournalRecord> ReadAll(Env* env, const std::string& dir, JournalTail* tail = nullptr,
                                   Status* status = nullptr) {
  std::vector<JournalRecord> out;
  Status s = ScanJournal(
      env, dir, 0,
      [&](const JournalRecord& r) {
        out.push_back(r);
        return Status::Ok();
      },
      tail);
  if (status != nullptr) *status = s;
  else EXPECT_TRUE(s.ok()) << s.ToString();
  return out;
}

// Records 1..n must be exactly the deterministic ones.
void ExpectPrefix(const std::vector<JournalRecord>& recs, uint64_t n) {
  ASSERT_EQ(recs.size(), n);
  for (uint64_t i = 1; i <= n; ++i) {
    const JournalRecord& r = recs[i - 1];
    ASSERT_EQ(r.seq, i);
    ASSERT_EQ(r.type, Type(i));
    ASSERT_EQ(r.key, Key(i));
    ASSERT_EQ(r.payload, Payload(i)) << "record " << i;
  }
}

void AppendN(Journal* j, uint64_t from, uint64_t to) {
  for (uint64_t i = from; i <= to; ++i) {
    auto seq = j->Append(Type(i), Key(i), Payload(i));
    ASSERT_TRUE(seq.ok()) << seq.status().ToString();
    ASSERT_EQ(*seq, i);
  }
}

std::string OnlySegment(Env* env, const std::string& dir) {
  auto kids = env->GetChildren(dir);
  EXPECT_TRUE(kids.ok());
  EXPECT_FALSE(kids->empty());
  return dir + "/" + kids->back();
}

TEST(JournalTest, AppendReplayReopenContinues) {
  TempDir d;
  Env* env = Env::Default();
  {
    auto j = Journal::Open(env, d.Sub("j"));
    ASSERT_TRUE(j.ok()) << j.status().ToString();
    EXPECT_EQ((*j)->last_seq(), 0u);
    AppendN(j->get(), 1, 20);
  }
  auto j = Journal::Open(env, d.Sub("j"));
  ASSERT_TRUE(j.ok());
  EXPECT_EQ((*j)->last_seq(), 20u);
  AppendN(j->get(), 21, 30);
  ExpectPrefix(ReadAll(env, d.Sub("j")), 30);
  std::vector<uint64_t> seen;
  ASSERT_SAIL_OK((*j)->Replay(25, [&](const JournalRecord& r) {
    seen.push_back(r.seq);
    return Status::Ok();
  }));
  EXPECT_EQ(seen, (std::vector<uint64_t>{26, 27, 28, 29, 30}));
  // A callback error stops the replay and is returned.
  Status stop = (*j)->Replay(0, [](const JournalRecord&) { return Status::Internal("stop"); });
  EXPECT_EQ(stop.code(), StatusCode::kInternal);
}

TEST(JournalTest, RejectsBadArguments) {
  TempDir d;
  auto j = Journal::Open(Env::Default(), d.Sub("j"));
  ASSERT_TRUE(j.ok());
  EXPECT_EQ((*j)->Append(0, "k", "p").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*j)->Append(1, std::string(257, 'k'), "p").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*j)->AppendBatch({}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*j)->last_seq(), 0u);
}

TEST(JournalTest, GroupCommitBatch) {
  TempDir d;
  auto j = Journal::Open(Env::Default(), d.Sub("j"));
  ASSERT_TRUE(j.ok());
  std::vector<std::string> keys, payloads;
  for (uint64_t i = 1; i <= 5; ++i) {
    keys.push_back(Key(i));
    payloads.push_back(Payload(i));
  }
  std::vector<Journal::Entry> batch;
  for (uint64_t i = 1; i <= 5; ++i) batch.push_back({Type(i), keys[i - 1], payloads[i - 1]});
  auto last = (*j)->AppendBatch(batch);
  ASSERT_TRUE(last.ok());
  EXPECT_EQ(*last, 5u);
  ExpectPrefix(ReadAll(Env::Default(), d.Sub("j")), 5);
}

TEST(JournalTest, SegmentsRollAndCompact) {
  TempDir d;
  Env* env = Env::Default();
  JournalOptions o;
  o.max_segment_bytes = 2000;
  auto j = Journal::Open(env, d.Sub("j"), o);
  ASSERT_TRUE(j.ok());
  AppendN(j->get(), 1, 60);
  EXPECT_GT((*j)->segment_count(), 3u);
  ExpectPrefix(ReadAll(env, d.Sub("j")), 60);
  const size_t before = (*j)->segment_count();
  ASSERT_SAIL_OK((*j)->DropBefore(40));
  EXPECT_LT((*j)->segment_count(), before);
  EXPECT_LE((*j)->first_seq(), 40u);
  std::vector<uint64_t> seen;
  ASSERT_SAIL_OK((*j)->Replay(0, [&](const JournalRecord& r) {
    seen.push_back(r.seq);
    return Status::Ok();
  }));
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.front(), (*j)->first_seq());
  EXPECT_EQ(seen.back(), 60u);
  ASSERT_SAIL_OK((*j)->DropBefore(1000));  // never drops the active segment
  EXPECT_EQ((*j)->segment_count(), 1u);
  j->reset();
  auto j2 = Journal::Open(env, d.Sub("j"), o);
  ASSERT_TRUE(j2.ok());
  EXPECT_EQ((*j2)->last_seq(), 60u);
  AppendN(j2->get(), 61, 62);
}

TEST(JournalTest, EmptyJournalStartsAtGivenSequence) {
  TempDir d;
  auto j = Journal::Open(Env::Default(), d.Sub("j"), {}, nullptr, 1001);
  ASSERT_TRUE(j.ok());
  auto s = (*j)->Append(1, "", "x");
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(*s, 1001u);
}

// Cut the file at every length inside the last record: Open recovers the
// records before it, reports the torn tail, and appends continue.
TEST(JournalTest, TruncatedTailAtEveryOffsetIsRecovered) {
  TempDir d;
  Env* env = Env::Default();
  {
    auto j = Journal::Open(env, d.Sub("j"));
    ASSERT_TRUE(j.ok());
    AppendN(j->get(), 1, 3);
  }
  const std::string seg = OnlySegment(env, d.Sub("j"));
  std::string full;
  ASSERT_SAIL_OK(env->ReadFileToString(seg, &full));
  const size_t last_len = kJournalRecordHeaderBytes + Key(3).size() + Payload(3).size();
  const size_t start = full.size() - last_len;
  for (size_t cut = start + 1; cut < full.size(); cut += 7) {
    TempDir d2;
    ASSERT_SAIL_OK(env->CreateDirIfMissing(d2.Sub("j")));
    const std::string seg2 = d2.Sub("j") + seg.substr(seg.rfind('/'));
    ASSERT_SAIL_OK(env->WriteFileAtomically(seg2, full.substr(0, cut)));
    JournalTail tail;
    auto j = Journal::Open(env, d2.Sub("j"), {}, &tail);
    ASSERT_TRUE(j.ok()) << j.status().ToString();
    EXPECT_EQ(tail.kind, JournalTail::Kind::kTruncated) << cut;
    EXPECT_EQ(tail.valid_bytes, start);
    EXPECT_EQ(tail.dropped_bytes, cut - start);
    EXPECT_EQ((*j)->last_seq(), 2u);
    AppendN(j->get(), 3, 4);
    ExpectPrefix(ReadAll(env, d2.Sub("j")), 4);
  }
}

TEST(JournalTest, BadChecksumInLastRecordIsATornTail) {
  TempDir d;
  Env* env = Env::Default();
  {
    auto j = Journal::Open(env, d.Sub("j"));
    ASSERT_TRUE(j.ok());
    AppendN(j->get(), 1, 3);
  }
  const std::string seg = OnlySegment(env, d.Sub("j"));
  std::string full;
  ASSERT_SAIL_OK(env->ReadFileToString(seg, &full));
  full[full.size() - 2] ^= 0x40;  // inside record 3's payload
  ASSERT_SAIL_OK(env->WriteFileAtomically(seg, full));
  JournalTail tail;
  auto j = Journal::Open(env, d.Sub("j"), {}, &tail);
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(tail.kind, JournalTail::Kind::kBadChecksum);
  EXPECT_EQ((*j)->last_seq(), 2u);
  ExpectPrefix(ReadAll(env, d.Sub("j")), 2);
}

TEST(JournalTest, DamageFollowedByValidRecordsIsCorruption) {
  TempDir d;
  Env* env = Env::Default();
  {
    auto j = Journal::Open(env, d.Sub("j"));
    ASSERT_TRUE(j.ok());
    AppendN(j->get(), 1, 5);
  }
  const std::string seg = OnlySegment(env, d.Sub("j"));
  std::string full;
  ASSERT_SAIL_OK(env->ReadFileToString(seg, &full));
  // Flip one bit in every byte of record 2 in turn: always refused. (Every
  // byte: the payload_len field, at +16..+19, once made the record look
  // truncated and the valid records after it were dropped as a "torn tail".)
  const size_t r1 = kJournalHeaderBytes + kJournalRecordHeaderBytes + Key(1).size() + Payload(1).size();
  const size_t r2len = kJournalRecordHeaderBytes + Key(2).size() + Payload(2).size();
  for (size_t off = r1; off < r1 + r2len; ++off) {
    std::string bad = full;
    bad[off] ^= 0x01;
    ASSERT_SAIL_OK(env->WriteFileAtomically(seg, bad));
    auto j = Journal::Open(env, d.Sub("j"));
    EXPECT_EQ(j.status().code(), StatusCode::kCorruption) << "offset " << off;
  }
}

TEST(JournalTest, SealedSegmentDamageIsCorruption) {
  TempDir d;
  Env* env = Env::Default();
  JournalOptions o;
  o.max_segment_bytes = 1000;
  {
    auto j = Journal::Open(env, d.Sub("j"), o);
    ASSERT_TRUE(j.ok());
    AppendN(j->get(), 1, 30);
    ASSERT_GT((*j)->segment_count(), 2u);
  }
  auto kids = env->GetChildren(d.Sub("j"));
  ASSERT_TRUE(kids.ok());
  const std::string first = d.Sub("j") + "/" + kids->front();
  std::string data;
  ASSERT_SAIL_OK(env->ReadFileToString(first, &data));
  ASSERT_SAIL_OK(env->WriteFileAtomically(first, data.substr(0, data.size() - 3)));  // truncated, but sealed
  auto j = Journal::Open(env, d.Sub("j"), o);
  EXPECT_EQ(j.status().code(), StatusCode::kCorruption);
  EXPECT_NE(j.status().message().find("sealed"), std::string::npos) << j.status().ToString();
  // A missing middle segment is a gap.
  ASSERT_SAIL_OK(env->WriteFileAtomically(first, data));
  ASSERT_SAIL_OK(env->RemoveFile(d.Sub("j") + "/" + (*kids)[1]));
  EXPECT_EQ(Journal::Open(env, d.Sub("j"), o).status().code(), StatusCode::kCorruption);
}

TEST(JournalTest, WrongMagicVersionAndHeaderChecksum) {
  TempDir d;
  Env* env = Env::Default();
  {
    auto j = Journal::Open(env, d.Sub("j"));
    ASSERT_TRUE(j.ok());
    AppendN(j->get(), 1, 2);
  }
  const std::string seg = OnlySegment(env, d.Sub("j"));
  std::string full;
  ASSERT_SAIL_OK(env->ReadFileToString(seg, &full));
  {
    std::string bad = full;
    bad[0] = 'X';
    ASSERT_SAIL_OK(env->WriteFileAtomically(seg, bad));
    EXPECT_EQ(Journal::Open(env, d.Sub("j")).status().code(), StatusCode::kCorruption);
  }
  {
    std::string bad = full;
    bad[8] = 2;  // version 2, checksum recomputed: a future format
    EncodeFixed64(bad.data() + 24, Checksum64(bad.data(), 24));
    ASSERT_SAIL_OK(env->WriteFileAtomically(seg, bad));
    auto j = Journal::Open(env, d.Sub("j"));
    EXPECT_EQ(j.status().code(), StatusCode::kUnsupported) << j.status().ToString();
  }
  {
    std::string bad = full;
    bad[17] ^= 1;  // first_seq without fixing the checksum
    ASSERT_SAIL_OK(env->WriteFileAtomically(seg, bad));
    EXPECT_EQ(Journal::Open(env, d.Sub("j")).status().code(), StatusCode::kCorruption);
  }
  {
    // A torn header of the newest segment (crash while creating it) is recovered.
    ASSERT_SAIL_OK(env->WriteFileAtomically(seg, full.substr(0, 11)));
    JournalTail tail;
    auto j = Journal::Open(env, d.Sub("j"), {}, &tail);
    ASSERT_TRUE(j.ok()) << j.status().ToString();
    EXPECT_EQ(tail.kind, JournalTail::Kind::kTruncated);
    AppendN(j->get(), 1, 1);
  }
}

// Every write and sync of an Append fails in turn, with ENOSPC and EIO: the
// append returns the error, nothing partial is left behind, acknowledged
// records stay intact, and appends succeed once the fault clears.
TEST(JournalTest, FaultAtEveryWriteAndSyncSite) {
  for (FaultOp op : {FaultOp::kWrite, FaultOp::kSync}) {
    for (int err : {ENOSPC, EIO}) {
      TempDir d;
      FaultInjectionEnv env(Env::Default());
      auto j = Journal::Open(&env, d.Sub("j"));
      ASSERT_TRUE(j.ok());
      AppendN(j->get(), 1, 3);
      env.SetError(op, err);
      for (int attempt = 0; attempt < 3; ++attempt) {
        auto s = (*j)->Append(Type(4), Key(4), Payload(4));
        ASSERT_FALSE(s.ok());
        EXPECT_EQ(s.status().code(), err == ENOSPC ? StatusCode::kNoSpace : StatusCode::kIOError);
        EXPECT_EQ((*j)->last_seq(), 3u);
      }
      // A crash now (power loss) keeps exactly the acknowledged records.
      {
        Status scan;
        auto recs = ReadAll(Env::Default(), d.Sub("j"), nullptr, &scan);
        ASSERT_TRUE(scan.ok()) << scan.ToString();
        EXPECT_LE(recs.size(), 4u);
      }
      env.ClearFaults();
      AppendN(j->get(), 4, 6);
      ExpectPrefix(ReadAll(&env, d.Sub("j")), 6);
      j->reset();
      ASSERT_SAIL_OK(env.DropUnsyncedData());
      auto j2 = Journal::Open(&env, d.Sub("j"));
      ASSERT_TRUE(j2.ok());
      EXPECT_EQ((*j2)->last_seq(), 6u);
      ExpectPrefix(ReadAll(&env, d.Sub("j")), 6);
    }
  }
}

// Append(…, sync = false) (the daemon's idle records): no fdatasync; a power
// loss may drop such records, never a synced one, and the next synced append
// makes them durable with itself.
TEST(JournalTest, UnsyncedAppendsBecomeDurableWithTheNextSyncedOne) {
  TempDir d;
  FaultInjectionEnv env(Env::Default());
  {
    auto j = Journal::Open(&env, d.Sub("j"));
    ASSERT_TRUE(j.ok());
    AppendN(j->get(), 1, 3);
    const uint64_t syncs = env.Count(FaultOp::kSync);
    ASSERT_TRUE((*j)->Append(Type(4), Key(4), Payload(4), /*sync=*/false).ok());
    ASSERT_TRUE((*j)->Append(Type(5), Key(5), Payload(5), /*sync=*/false).ok());
    EXPECT_EQ(env.Count(FaultOp::kSync), syncs);
    // A failing sync does not fail an unsynced append.
    env.SetError(FaultOp::kSync, EIO);
    EXPECT_TRUE((*j)->Append(Type(6), Key(6), Payload(6), /*sync=*/false).ok());
    env.ClearFaults();
  }
  ASSERT_SAIL_OK(env.DropUnsyncedData());  // power loss
  {
    auto j = Journal::Open(&env, d.Sub("j"));
    ASSERT_TRUE(j.ok());
    EXPECT_EQ((*j)->last_seq(), 3u);  // the unsynced records are gone, the synced ones intact
    ExpectPrefix(ReadAll(&env, d.Sub("j")), 3);
    ASSERT_TRUE((*j)->Append(Type(4), Key(4), Payload(4), /*sync=*/false).ok());
    ASSERT_TRUE((*j)->Append(Type(5), Key(5), Payload(5)).ok());
  }
  ASSERT_SAIL_OK(env.DropUnsyncedData());
  auto j = Journal::Open(&env, d.Sub("j"));
  ASSERT_TRUE(j.ok());
  EXPECT_EQ((*j)->last_seq(), 5u);  // record 4 became durable with 5
  ExpectPrefix(ReadAll(&env, d.Sub("j")), 5);
}

// A segment roll after unsynced records syncs the old segment first, so a
// power loss cannot leave a gap between the segments.
TEST(JournalTest, RollSyncsUnsyncedRecordsOfTheOldSegment) {
  TempDir d;
  FaultInjectionEnv env(Env::Default());
  JournalOptions o;
  o.max_segment_bytes = 256;
  {
    auto j = Journal::Open(&env, d.Sub("j"), o);
    ASSERT_TRUE(j.ok());
    AppendN(j->get(), 1, 1);
    for (int i = 2; i <= 12; ++i) ASSERT_TRUE((*j)->Append(Type(i), Key(i), Payload(i), i % 4 != 0).ok());
    ASSERT_GE((*j)->segment_count(), 2u);
  }
  ASSERT_SAIL_OK(env.DropUnsyncedData());
  auto j = Journal::Open(&env, d.Sub("j"), o);
  ASSERT_TRUE(j.ok());
  // Records 4 and 8 were written unsynced and survive (a later synced append
  // or roll covered them); 12, the last, was unsynced and is lost.
  EXPECT_EQ((*j)->last_seq(), 11u);
  ExpectPrefix(ReadAll(&env, d.Sub("j")), (*j)->last_seq());
}

// Faults while starting a new segment: the append fails cleanly (or goes on
// in the old segment), nothing acknowledged is lost, and rolling works later.
TEST(JournalTest, FaultsWhileRollingSegments) {
  for (FaultOp op : {FaultOp::kCreate, FaultOp::kWrite, FaultOp::kSync, FaultOp::kSyncDir}) {
    TempDir d;
    FaultInjectionEnv env(Env::Default());
    JournalOptions o;
    o.max_segment_bytes = 600;
    auto j = Journal::Open(&env, d.Sub("j"), o);
    ASSERT_TRUE(j.ok());
    uint64_t acked = 0;
    for (uint64_t i = 1; i <= 40; ++i) {
      if (i % 5 == 0) env.FailNth(op, 1, i % 10 == 0 ? ENOSPC : EIO);
      auto s = (*j)->Append(Type(acked + 1), Key(acked + 1), Payload(acked + 1));
      env.ClearFaults();
      if (s.ok()) {
        ASSERT_EQ(*s, acked + 1);
        acked = *s;
      }
    }
    EXPECT_GT((*j)->segment_count(), 2u) << FaultOpName(op);
    EXPECT_GT(acked, 20u);
    j->reset();
    ASSERT_SAIL_OK(env.DropUnsyncedData());
    auto j2 = Journal::Open(&env, d.Sub("j"), o);
    ASSERT_TRUE(j2.ok()) << FaultOpName(op) << ": " << j2.status().ToString();
    EXPECT_EQ((*j2)->last_seq(), acked);
    ExpectPrefix(ReadAll(&env, d.Sub("j")), acked);
  }
}

// The tail repair itself can fail (truncate refused): appends keep failing
// with a clear error until it succeeds.
TEST(JournalTest, FailedRepairBlocksAppendsUntilItSucceeds) {
  TempDir d;
  FaultInjectionEnv env(Env::Default());
  auto j = Journal::Open(&env, d.Sub("j"));
  ASSERT_TRUE(j.ok());
  AppendN(j->get(), 1, 2);
  env.TearNthWrite(1, 10);
  env.SetError(FaultOp::kTruncate, EIO);
  EXPECT_FALSE((*j)->Append(Type(3), Key(3), Payload(3)).ok());
  EXPECT_FALSE((*j)->health().ok());
  auto again = (*j)->Append(Type(3), Key(3), Payload(3));
  EXPECT_FALSE(again.ok());
  EXPECT_NE(again.status().message().find("cannot persist"), std::string::npos) << again.status().ToString();
  env.ClearFaults();
  AppendN(j->get(), 3, 4);
  EXPECT_TRUE((*j)->health().ok());
  ExpectPrefix(ReadAll(&env, d.Sub("j")), 4);
}

// A torn write followed by a process crash (the prefix stays on disk): the
// reopened journal cuts it and holds exactly the acknowledged records.
TEST(JournalTest, TornWriteThenCrashRecovers) {
  for (size_t keep : {1u, 8u, 23u, 24u, 40u}) {
    TempDir d;
    FaultInjectionEnv env(Env::Default());
    {
      auto j = Journal::Open(&env, d.Sub("j"));
      ASSERT_TRUE(j.ok());
      AppendN(j->get(), 1, 5);
      env.TearNthWrite(1, keep);
      env.SetError(FaultOp::kTruncate, EIO);  // the immediate repair fails too: the tail stays torn
      EXPECT_FALSE((*j)->Append(Type(6), Key(6), Payload(6)).ok());
    }
    env.ClearFaults();
    JournalTail tail;
    auto j = Journal::Open(&env, d.Sub("j"), {}, &tail);
    ASSERT_TRUE(j.ok()) << j.status().ToString();
    EXPECT_NE(tail.kind, JournalTail::Kind::kClean) << keep;
    EXPECT_EQ(tail.dropped_bytes, keep);
    EXPECT_EQ((*j)->last_seq(), 5u);
    AppendN(j->get(), 6, 7);
    ExpectPrefix(ReadAll(&env, d.Sub("j")), 7);
  }
}

// kill -9 of a real child process in the middle of appending: after each
// kill, the journal holds every acknowledged record (and at most one more,
// durable but not yet acknowledged), intact and in order.
TEST(JournalTest, KillNineMidAppendLosesNothingAcknowledged) {
  TempDir d;
  Env* env = Env::Default();
  std::mt19937_64 rng(20070601);
  uint64_t total_acked = 0;
  for (int round = 0; round < 12; ++round) {
    const uint64_t start = total_acked + 1;
    Child child([&](int fd) {
      auto j = Journal::Open(env, d.Sub("j"));
      if (!j.ok()) ::_exit(2);
      if ((*j)->last_seq() + 1 < start) ::_exit(4);
      for (uint64_t i = (*j)->last_seq() + 1;; ++i) {
        auto s = (*j)->Append(Type(i), Key(i), Payload(i));
        if (!s.ok() || *s != i) ::_exit(5);
        Child::Report(fd, i);
      }
    });
    const uint64_t wait_for = 1 + rng() % 40;
    uint64_t acked = 0, v = 0;
    for (uint64_t k = 0; k < wait_for && child.ReadReport(&v); ++k) acked = v;
    // Kill at a random point of the next append (no sleep-based timing).
    for (uint64_t spin = rng() % 20000; spin > 0; --spin) asm volatile("");
    int st = child.Kill();
    ASSERT_TRUE(WIFSIGNALED(st)) << "child exited early with " << WEXITSTATUS(st);
    // Every ack the child sent before it died counts, including unread ones.
    while (child.ReadReport(&v)) acked = v;
    ASSERT_GE(acked, start);
    JournalTail tail;
    Status scan;
    auto recs = ReadAll(env, d.Sub("j"), &tail, &scan);
    ASSERT_TRUE(scan.ok()) << scan.ToString();
    ASSERT_GE(recs.size(), acked);
    ASSERT_LE(recs.size(), acked + 1);  // at most the one durable but not yet acknowledged
    ExpectPrefix(recs, recs.size());
    total_acked = recs.size();
  }
}

}  // namespace
}  // namespace sail::storage
