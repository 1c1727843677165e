#include "util/env.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "tests/storage/test_util.h"

namespace sail {
namespace {

using storage::testing::Bytes;
using storage::testing::TempDir;

std::string Slurp(Env* env, const std::string& path) {
  std::string s;
  Status st = env->ReadFileToString(path, &s);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return s;
}

Status WriteAll(Env* env, const std::string& path, std::string_view data, bool sync) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> f, env->NewWritableFile(path));
  SAIL_RETURN_IF_ERROR(f->Append(data));
  if (sync) SAIL_RETURN_IF_ERROR(f->Sync());
  return f->Close();
}

TEST(PosixEnvTest, WriteAppendPwriteTruncateRead) {
  TempDir dir;
  Env* env = Env::Default();
  const std::string p = dir.Sub("f");
  {
    auto f = env->NewWritableFile(p);
    ASSERT_TRUE(f.ok());
    ASSERT_SAIL_OK((*f)->Append("hello "));
    ASSERT_SAIL_OK((*f)->Append("world"));
    EXPECT_EQ((*f)->Size(), 11u);
    ASSERT_SAIL_OK((*f)->Write(0, "J"));
    ASSERT_SAIL_OK((*f)->Sync());
  }
  EXPECT_EQ(Slurp(env, p), "Jello world");
  {
    auto f = env->NewAppendableFile(p);
    ASSERT_TRUE(f.ok());
    EXPECT_EQ((*f)->Size(), 11u);
    ASSERT_SAIL_OK((*f)->Append("!"));
    ASSERT_SAIL_OK((*f)->Truncate(5));
    ASSERT_SAIL_OK((*f)->Append("?"));
  }
  EXPECT_EQ(Slurp(env, p), "Jello?");
  auto r = env->NewRandomAccessFile(p);
  ASSERT_TRUE(r.ok());
  char buf[4];
  ASSERT_SAIL_OK((*r)->ReadExact(1, 4, buf));
  EXPECT_EQ(std::string(buf, 4), "ello");
  Status s = (*r)->ReadExact(3, 4, buf);
  EXPECT_EQ(s.code(), StatusCode::kCorruption);  // short read
  auto seq = env->NewSequentialFile(p);
  ASSERT_TRUE(seq.ok());
  ASSERT_SAIL_OK((*seq)->Skip(2));
  size_t got = 0;
  ASSERT_SAIL_OK((*seq)->Read(10, buf, &got));
  EXPECT_EQ(got, 4u);
  auto size = env->GetFileSize(p);
  ASSERT_TRUE(size.ok());
  EXPECT_EQ(*size, 6u);
}

TEST(PosixEnvTest, DirectoryOperations) {
  TempDir dir;
  Env* env = Env::Default();
  ASSERT_SAIL_OK(env->CreateDirIfMissing(dir.Sub("d")));
  ASSERT_SAIL_OK(env->CreateDirIfMissing(dir.Sub("d")));  // idempotent
  ASSERT_SAIL_OK(WriteAll(env, dir.Sub("d/b"), "2", true));
  ASSERT_SAIL_OK(WriteAll(env, dir.Sub("d/a"), "1", true));
  ASSERT_SAIL_OK(env->SyncDir(dir.Sub("d")));
  auto kids = env->GetChildren(dir.Sub("d"));
  ASSERT_TRUE(kids.ok());
  EXPECT_EQ(*kids, (std::vector<std::string>{"a", "b"}));
  ASSERT_SAIL_OK(env->RenameFile(dir.Sub("d/a"), dir.Sub("d/b")));
  EXPECT_EQ(Slurp(env, dir.Sub("d/b")), "1");
  EXPECT_FALSE(env->FileExists(dir.Sub("d/a")));
  ASSERT_SAIL_OK(env->TruncateFile(dir.Sub("d/b"), 3));
  EXPECT_EQ(Slurp(env, dir.Sub("d/b")), std::string("1\0\0", 3));
  ASSERT_SAIL_OK(env->RemoveFile(dir.Sub("d/b")));
  EXPECT_EQ(env->RemoveFile(dir.Sub("d/b")).code(), StatusCode::kNotFound);
  EXPECT_EQ(env->GetFileSize(dir.Sub("nope")).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(env->NewSequentialFile(dir.Sub("nope")).status().code(), StatusCode::kNotFound);
  ASSERT_SAIL_OK(env->RemoveDir(dir.Sub("d")));
  ASSERT_SAIL_OK(WriteAll(env, dir.Sub("file"), "x", false));
  EXPECT_EQ(env->CreateDirIfMissing(dir.Sub("file")).code(), StatusCode::kFailedPrecondition);
}

TEST(PosixEnvTest, WriteFileAtomically) {
  TempDir dir;
  Env* env = Env::Default();
  ASSERT_SAIL_OK(env->WriteFileAtomically(dir.Sub("CURRENT"), "one"));
  ASSERT_SAIL_OK(env->WriteFileAtomically(dir.Sub("CURRENT"), "two"));
  EXPECT_EQ(Slurp(env, dir.Sub("CURRENT")), "two");
  EXPECT_FALSE(env->FileExists(dir.Sub("CURRENT.tmp")));
}

TEST(PosixEnvTest, LockRefusesASecondHolder) {
  TempDir dir;
  Env* env = Env::Default();
  auto a = env->LockFile(dir.Sub("LOCK"));
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  auto b = env->LockFile(dir.Sub("LOCK"));
  EXPECT_EQ(b.status().code(), StatusCode::kFailedPrecondition);
  // A different process is refused too.
  storage::testing::Child child([&](int fd) {
    auto c = env->LockFile(dir.Sub("LOCK"));
    storage::testing::Child::Report(fd, c.ok() ? 1 : 0);
  });
  uint64_t got = 9;
  ASSERT_TRUE(child.ReadReport(&got));
  EXPECT_EQ(got, 0u);
  child.Wait();
  a->reset();
  auto d = env->LockFile(dir.Sub("LOCK"));
  EXPECT_TRUE(d.ok());
}

TEST(PosixEnvTest, MappedRegionSharesWithFileAndSyncs) {
  TempDir dir;
  Env* env = Env::Default();
  const std::string p = dir.Sub("m");
  ASSERT_SAIL_OK(WriteAll(env, p, std::string(8192, 'a'), true));
  auto m = env->MapFile(p, 0, 8192, true);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  std::memcpy((*m)->data() + 4096, "zz", 2);
  ASSERT_SAIL_OK((*m)->Sync(4096, 2));
  EXPECT_EQ(Slurp(env, p).substr(4096, 3), "zza");
  EXPECT_EQ((*m)->Sync(8000, 500).code(), StatusCode::kOutOfRange);
  EXPECT_EQ(env->MapFile(p, 0, 9000, false).status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(env->MapFile(p, 100, 10, false).status().code(), StatusCode::kInvalidArgument);
  auto ro = env->MapFile(p, 4096, 4096, false);
  ASSERT_TRUE(ro.ok());
  EXPECT_EQ(std::string((*ro)->data(), 2), "zz");
}

TEST(FaultInjectionEnvTest, StickyErrorsMapToStatusCodes) {
  TempDir dir;
  FaultInjectionEnv env(Env::Default());
  auto f = env.NewWritableFile(dir.Sub("f"));
  ASSERT_TRUE(f.ok());
  env.SetError(FaultOp::kWrite, ENOSPC);
  EXPECT_EQ((*f)->Append("x").code(), StatusCode::kNoSpace);
  EXPECT_EQ((*f)->Append("x").code(), StatusCode::kNoSpace);
  env.SetError(FaultOp::kWrite, EIO);
  EXPECT_EQ((*f)->Append("x").code(), StatusCode::kIOError);
  env.SetError(FaultOp::kWrite, 0);
  ASSERT_SAIL_OK((*f)->Append("ok"));
  env.SetError(FaultOp::kSync, EIO);
  EXPECT_EQ((*f)->Sync().code(), StatusCode::kIOError);
  env.ClearFaults();
  ASSERT_SAIL_OK((*f)->Sync());
  env.SetError(FaultOp::kRename, ENOSPC);
  EXPECT_EQ(env.RenameFile(dir.Sub("f"), dir.Sub("g")).code(), StatusCode::kNoSpace);
  env.SetError(FaultOp::kSyncDir, EIO);
  EXPECT_EQ(env.SyncDir(dir.path()).code(), StatusCode::kIOError);
  env.SetError(FaultOp::kCreate, ENOSPC);
  EXPECT_EQ(env.NewWritableFile(dir.Sub("h")).status().code(), StatusCode::kNoSpace);
  env.ClearFaults();
  ASSERT_SAIL_OK(env.RenameFile(dir.Sub("f"), dir.Sub("g")));
  EXPECT_EQ(Slurp(&env, dir.Sub("g")), "ok");
  EXPECT_GE(env.Count(FaultOp::kWrite), 4u);
}

TEST(FaultInjectionEnvTest, FailNthAndTornWrite) {
  TempDir dir;
  FaultInjectionEnv env(Env::Default());
  auto f = env.NewWritableFile(dir.Sub("f"));
  ASSERT_TRUE(f.ok());
  env.FailNth(FaultOp::kWrite, 3, EIO);
  ASSERT_SAIL_OK((*f)->Append("a"));
  ASSERT_SAIL_OK((*f)->Append("b"));
  EXPECT_EQ((*f)->Append("c").code(), StatusCode::kIOError);
  ASSERT_SAIL_OK((*f)->Append("d"));  // only the 3rd failed
  env.TearNthWrite(1, 3);
  Status torn = (*f)->Append("123456");
  EXPECT_EQ(torn.code(), StatusCode::kIOError);
  EXPECT_NE(torn.message().find("torn"), std::string::npos);
  EXPECT_EQ(Slurp(&env, dir.Sub("f")), "abd123");  // the prefix reached the file
}

TEST(FaultInjectionEnvTest, DropUnsyncedDataModelsPowerLoss) {
  TempDir dir;
  Env* base = Env::Default();
  // A file that exists (and is durable) before the env starts tracking.
  ASSERT_SAIL_OK(WriteAll(base, dir.Sub("old"), "0123456789", true));
  ASSERT_SAIL_OK(base->SyncDir(dir.path()));
  FaultInjectionEnv env(base);
  {
    auto f = env.NewAppendableFile(dir.Sub("old"));
    ASSERT_TRUE(f.ok());
    ASSERT_SAIL_OK((*f)->Write(2, "AB"));   // overwrite inside the synced part
    ASSERT_SAIL_OK((*f)->Append("tail"));   // extend
    ASSERT_SAIL_OK((*f)->Write(3, "C"));    // overlapping second overwrite
  }
  {
    auto f = env.NewWritableFile(dir.Sub("synced-new"));
    ASSERT_TRUE(f.ok());
    ASSERT_SAIL_OK((*f)->Append("durable"));
    ASSERT_SAIL_OK((*f)->Sync());
    ASSERT_SAIL_OK((*f)->Append("-lost"));
  }
  ASSERT_SAIL_OK(env.SyncDir(dir.path()));
  {
    auto f = env.NewWritableFile(dir.Sub("unsynced-dir"));
    ASSERT_TRUE(f.ok());
    ASSERT_SAIL_OK((*f)->Append("x"));
    ASSERT_SAIL_OK((*f)->Sync());  // data synced, directory entry not
  }
  EXPECT_EQ(Slurp(&env, dir.Sub("old")), "01AC456789tail");
  ASSERT_SAIL_OK(env.DropUnsyncedData());
  EXPECT_EQ(Slurp(base, dir.Sub("old")), "0123456789");
  EXPECT_EQ(Slurp(base, dir.Sub("synced-new")), "durable");
  EXPECT_FALSE(base->FileExists(dir.Sub("unsynced-dir")));
}

TEST(FaultInjectionEnvTest, UnsyncedRenameIsUndone) {
  TempDir dir;
  Env* base = Env::Default();
  ASSERT_SAIL_OK(WriteAll(base, dir.Sub("CURRENT"), "v1", true));
  ASSERT_SAIL_OK(base->SyncDir(dir.path()));
  FaultInjectionEnv env(base);
  ASSERT_SAIL_OK(WriteAll(&env, dir.Sub("CURRENT.tmp"), "v2", true));
  ASSERT_SAIL_OK(env.RenameFile(dir.Sub("CURRENT.tmp"), dir.Sub("CURRENT")));
  EXPECT_EQ(Slurp(base, dir.Sub("CURRENT")), "v2");
  ASSERT_SAIL_OK(env.DropUnsyncedData());
  EXPECT_EQ(Slurp(base, dir.Sub("CURRENT")), "v1");
  EXPECT_FALSE(base->FileExists(dir.Sub("CURRENT.tmp")));  // its creation was never dir-synced
  // The full protocol survives the same power loss.
  ASSERT_SAIL_OK(env.WriteFileAtomically(dir.Sub("CURRENT"), "v3"));
  ASSERT_SAIL_OK(env.DropUnsyncedData());
  EXPECT_EQ(Slurp(base, dir.Sub("CURRENT")), "v3");
  auto kids = base->GetChildren(dir.path());
  ASSERT_TRUE(kids.ok());
  EXPECT_EQ(*kids, std::vector<std::string>{"CURRENT"});
}

TEST(FaultInjectionEnvTest, AtomicWriteFailsCleanlyAtEverySite) {
  TempDir dir;
  Env* base = Env::Default();
  ASSERT_SAIL_OK(base->WriteFileAtomically(dir.Sub("CURRENT"), "old"));
  for (FaultOp op : {FaultOp::kCreate, FaultOp::kWrite, FaultOp::kSync, FaultOp::kRename, FaultOp::kSyncDir}) {
    for (int err : {ENOSPC, EIO}) {
      FaultInjectionEnv env(base);
      env.SetError(op, err);
      Status s = env.WriteFileAtomically(dir.Sub("CURRENT"), Bytes(7, 100));
      EXPECT_FALSE(s.ok()) << FaultOpName(op);
      EXPECT_EQ(s.code(), err == ENOSPC ? StatusCode::kNoSpace : StatusCode::kIOError);
      ASSERT_SAIL_OK(env.DropUnsyncedData());
      EXPECT_EQ(Slurp(base, dir.Sub("CURRENT")), "old") << FaultOpName(op);
      EXPECT_FALSE(base->FileExists(dir.Sub("CURRENT.tmp")));
    }
  }
}

}  // namespace
}  // namespace sail
